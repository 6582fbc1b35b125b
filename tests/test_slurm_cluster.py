"""A sweep and a class grading pushed through a real one-node SLURM cluster
(``scripts/slurm-local.sh``) with ``hydra/launcher=slurm``, as job arrays, give the results of the
local launchers. Without root or the Debian packages (slurmctld, slurmd, slurm-client, munge)
these tests skip with one line saying why; ``.ci/run`` installs the packages."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pytest
import yaml

from eval.grading.synthetic import short_rubric, write_class
from eval.results import load_metrics

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "slurm-local.sh"
SMALL = ["dataset=sim", "dataset.n_steps=300", "output.plots=false"]
TIMING = {"runtime_s", "step_time_mean_ms", "step_time_max_ms", "jit_s", "wall_s", "files"}
SLURM = ["hydra/launcher=slurm", "hydra.launcher.timeout_min=10", "hydra.launcher.mem_gb=1"]


def _why_not() -> str | None:
    if os.geteuid() != 0:
        return "the local SLURM cluster needs root (scripts/slurm-local.sh starts its daemons)"
    missing = [b for b in ("munged", "slurmctld", "slurmd", "sbatch") if shutil.which(b) is None]
    if missing:
        return f"SLURM or munge not installed (no {', '.join(missing)}; .ci/run installs them)"
    return None


@pytest.fixture(scope="module")
def slurm_env() -> Iterator[dict[str, str]]:
    """The environment of a client of the local cluster (brought up here if it is not up)."""
    reason = _why_not()
    if reason:
        pytest.skip(reason)
    was_up = subprocess.run([SCRIPT, "status"], capture_output=True).returncode == 0
    up = subprocess.run([SCRIPT, "up"], capture_output=True, text=True, timeout=120)
    assert up.returncode == 0, up.stderr
    conf = re.search(r"export SLURM_CONF=(\S+)", up.stdout)
    assert conf is not None, up.stdout
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg", "SLURM_CONF": conf[1]}
    env.pop("HYDRA_FULL_ERROR", None)
    yield env
    if not was_up:
        subprocess.run([SCRIPT, "down"], capture_output=True, timeout=120)


def run_py(env: dict[str, str], *args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=900
    )


def _array_tasks(sweep_dir: Path) -> set[str]:
    """SLURM job ids of the array tasks submitit ran (its log folders are named JOB_TASK)."""
    return {
        p.name
        for p in (sweep_dir / ".submitit").iterdir()
        if p.is_dir() and re.fullmatch(r"\d+_\d+", p.name)
    }


def _results(sweep_dir: Path) -> dict[str, dict]:
    return {
        d.name: {k: v for k, v in load_metrics(d).items() if k not in TIMING}
        for d in sorted(sweep_dir.iterdir())
        if (d / "metrics.json").exists()
    }


def test_slurm_script_refuses_bad_usage() -> None:
    proc = subprocess.run([SCRIPT, "sideways"], capture_output=True, text=True)
    assert proc.returncode == 2 and "usage:" in proc.stderr


@pytest.mark.slow
def test_sweep_through_slurm_equals_the_local_launcher(
    slurm_env: dict[str, str], tmp_path: Path
) -> None:
    over = ["particles=10,30", "seed=0,1", *SMALL]
    local = run_py(slurm_env, "-m", "eval", "-m", *over, f"hydra.sweep.dir={tmp_path / 'l'}",
                   cwd=tmp_path)  # fmt: skip
    assert local.returncode == 0, local.stderr
    sl = tmp_path / "slurm"
    proc = run_py(slurm_env, "-m", "eval", "-m", *SLURM, *over, f"hydra.sweep.dir={sl}",
                  cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    tasks = _array_tasks(sl)
    assert len(tasks) == 4 and len({t.split("_")[0] for t in tasks}) == 1  # one array, 4 tasks
    assert _results(sl) == _results(tmp_path / "l") and len(_results(sl)) == 4
    # batched through SLURM: 2 array tasks of 2 runs each, the same numbers again
    bt = tmp_path / "batched"
    proc = run_py(slurm_env, "-m", "eval", "-m", *SLURM, "hydra.sweeper.runs_per_job=2", *over,
                  f"hydra.sweep.dir={bt}", cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(_array_tasks(bt)) == 2
    assert _results(bt) == _results(tmp_path / "l")
    # resume: repeating the command submits nothing
    again = run_py(slurm_env, "-m", "eval", "-m", *SLURM, *over, f"hydra.sweep.dir={sl}",
                   cwd=tmp_path)  # fmt: skip
    assert again.returncode == 0 and "4 already finished, 0 launched" in again.stdout
    assert _array_tasks(sl) == tasks


RUBRIC = short_rubric("slurm-class", time_limit=30)


@pytest.mark.slow
def test_class_through_slurm_equals_joblib(slurm_env: dict[str, str], tmp_path: Path) -> None:
    subs = tmp_path / "subs"
    ids = write_class(subs, 4, broken_every=4)
    rubric = tmp_path / "rubric.yaml"
    rubric.write_text(yaml.safe_dump(RUBRIC))
    frames = {}
    for name, launcher in (
        ("joblib", ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]),
        ("slurm", SLURM),
    ):
        out = tmp_path / name
        proc = run_py(slurm_env, "-m", "eval.grade", f"submissions={subs}", f"rubric={rubric}",
                      f"out={out}", *launcher, cwd=tmp_path)  # fmt: skip
        assert proc.returncode == 0, proc.stderr[-3000:]
        frames[name] = pd.read_csv(out / "grades.csv").drop(columns="wall_s")
    assert len(_array_tasks(tmp_path / "slurm")) == 4
    pd.testing.assert_frame_equal(frames["joblib"], frames["slurm"])
    assert list(frames["slurm"]["student"]) == ids
    status = dict(zip(frames["slurm"]["student"], frames["slurm"]["status"], strict=True))
    assert status[ids[3]] == "exception" and {status[i] for i in ids[:3]} == {"ok"}
    doc = json.loads((tmp_path / "slurm" / "students" / ids[3] / "results.json").read_text())
    assert "generated fault at step 37" in json.dumps(doc)
