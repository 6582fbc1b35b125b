"""The resume sweeper (eval/sweeper.py) and batched runs (eval/batch.py): plans equal to Hydra's
own composition, finished runs dropped before launching, failures recorded and retried, batched
runs giving the numbers of single runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from eval import batch, results
from eval.report import collect_runs, write_report
from eval.results import FAILED_FILE, is_complete, load_failure, load_metrics
from eval.sweeper import PlannedRun, Planner, check_launched

REPO = Path(__file__).resolve().parents[1]
SMALL = ["dataset=sim", "dataset.n_steps=300", "output.plots=false"]
#: Metrics that are timings (differ between any two runs), and file sizes (steps.csv has the
#: time of each step).
TIMING = {"runtime_s", "step_time_mean_ms", "step_time_max_ms", "jit_s", "wall_s", "files"}


def run_py(*args: str, cwd: Path, timeout: int = 600) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )


def sweep(sweep_dir: Path, *overrides: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return run_py("-m", "eval", "-m", *overrides, f"hydra.sweep.dir={sweep_dir}", cwd=cwd)


def run_dirs(sweep_dir: Path) -> list[Path]:
    return sorted(p for p in sweep_dir.iterdir() if p.is_dir() and (p / ".hydra").is_dir())


# -- the planner against Hydra's composition -----------------------------------------------------


def _jobs(overrides: list[str]) -> list[list[str]]:
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_overrides(overrides)
    return [list(j) for j in BasicSweeper.split_arguments(parsed, None)[0]]


def test_planner_configs_and_dirs_equal_full_composition(tmp_path: Path) -> None:
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.types import RunMode

    grid = [
        "estimator=pf,ekf",
        "start=known,unknown",
        "particles=10,20",
        "seed=0,3",
        "resample_threshold=null,0.5",
        "dataset=sim",
        "dataset.n_steps=300,400",
        "output.plots=false",
    ]
    with initialize_config_dir(config_dir=str(REPO / "configs"), version_base="1.3"):
        loader = GlobalHydra.instance().config_loader()
        master = loader.load_configuration(
            "config", [f"hydra.sweep.dir={tmp_path}"], run_mode=RunMode.MULTIRUN
        )
        planner = Planner(loader, master)
        jobs = _jobs(grid)
        assert len(jobs) == 64
        plans = planner.plan(jobs)
        assert planner.compositions == 4  # one per estimator x start, not one per run
        for job, plan in zip(jobs, plans, strict=True):
            full = loader.load_sweep_config(master, job)
            from eval.sweeper import task_config

            assert plan.config == task_config(full), job
            assert plan.out_dir == tmp_path / str(full.hydra.sweep.subdir), job
            assert not plan.finished
        # a config with an interpolation takes the general path (a copy of Hydra's config,
        # Hydra's own override code, then resolving): the interpolation follows the seed
        grid2 = ["+tag=${seed}", "seed=0,3", "particles=10,20", "start=known"]
        planner2 = Planner(loader, master)
        plans2 = planner2.plan(_jobs(grid2))
        assert planner2.compositions == 1
        for job, plan in zip(_jobs(grid2), plans2, strict=True):
            full = loader.load_sweep_config(master, job)
            assert plan.config == task_config(full), job
            assert plan.out_dir == tmp_path / str(full.hydra.sweep.subdir), job
        assert [p.config["tag"] for p in plans2] == [0, 0, 3, 3]
    # the values are Hydra's parsed values (ints stay ints, null is None)
    assert {type(p.config["particles"]) for p in plans} == {int}
    assert {p.config["resample_threshold"] for p in plans} == {None, 0.5}


# -- resume, failures ---------------------------------------------------------------------------


def test_failing_run_is_recorded_and_only_it_is_retried(tmp_path: Path) -> None:
    sd = tmp_path / "s"
    # particles=0 is bad input: recorded as failed; the sweep goes on with the others
    first = sweep(sd, "particles=10,0", "seed=0,1", *SMALL, cwd=tmp_path)
    assert first.returncode == 1, first.stderr
    assert "Traceback" not in first.stderr
    assert "sweep: 4 runs, 0 already finished, 4 launched, 2 failed" in first.stdout
    assert "error: 2 of 4 runs failed" in first.stderr
    dirs = {d.name: d for d in run_dirs(sd)}
    bad = [d for n, d in dirs.items() if "particles=0" in n.split(",")]
    good = [d for n, d in dirs.items() if "particles=10" in n.split(",")]
    assert len(bad) == 2 and len(good) == 2
    for d in bad:
        fail = load_failure(d)
        assert fail is not None and fail["kind"] == "bad_input"
        assert fail["error"] == "particles must be an integer in [1, 50,000,000], got 0"
        assert not is_complete(d)
    assert all(is_complete(d) and not (d / FAILED_FILE).exists() for d in good)
    report = (sd / "report.md").read_text()
    assert "## Failed runs" in report and report.count("particles must be an integer") == 2
    assert len(pd.read_csv(sd / "results.csv")) == 2
    # repeating the command retries only the failed runs
    stamps = {d: (d / "metrics.json").stat().st_mtime_ns for d in good}
    again = sweep(sd, "particles=10,0", "seed=0,1", *SMALL, cwd=tmp_path)
    assert again.returncode == 1
    assert "sweep: 4 runs, 2 already finished, 2 launched, 2 failed" in again.stdout
    assert {d: (d / "metrics.json").stat().st_mtime_ns for d in good} == stamps


def test_repeating_a_finished_sweep_launches_nothing(tmp_path: Path) -> None:
    sd = tmp_path / "s"
    over = ["particles=10,20", "seed=0,1", *SMALL]
    assert sweep(sd, *over, cwd=tmp_path).returncode == 0
    before = {p: p.stat().st_mtime_ns for p in sd.rglob("*") if p.is_file()}
    again = sweep(sd, *over, cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert "sweep: 4 runs, 4 already finished, 0 launched, 0 failed" in again.stdout
    assert "is up to date (no run changed)" in again.stdout
    after = {p: p.stat().st_mtime_ns for p in sd.rglob("*") if p.is_file() and p in before}
    changed = {p.name for p in before if after.get(p) != before[p]}
    assert changed <= {"multirun.yaml"}, changed  # no run and no report file was rewritten
    # one result changing (here: removed) makes the report stale again
    (run_dirs(sd)[0] / "metrics.json").unlink()
    third = sweep(sd, *over, cwd=tmp_path)
    assert "1 launched" in third.stdout and "up to date" not in third.stdout


def test_run_one_records_an_exception_with_its_traceback(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import eval.runner

    def broken(cfg: dict, out_dir: Path, **kwargs: object) -> None:
        raise ZeroDivisionError("the filter divided by zero")

    monkeypatch.setattr(eval.runner, "run", broken)
    value = batch.run_one({"seed": 0, "output": {}}, tmp_path)
    assert value is None
    fail = load_failure(tmp_path)
    assert fail is not None and fail["kind"] == "error"
    assert fail["error"] == "ZeroDivisionError: the filter divided by zero"
    assert "Traceback" in fail["traceback"] and "broken" in fail["traceback"]
    assert fail["config"] == {"seed": 0, "output": {"progress": False}}


def test_a_lost_job_is_recorded_as_lost(tmp_path: Path) -> None:
    done, lost, failed = tmp_path / "done", tmp_path / "lost", tmp_path / "failed"
    done.mkdir()
    (done / "metrics.json").write_text('{"complete": true}')
    results.record_failure(failed, "ValueError: bad", kind="error")
    runs = [PlannedRun((), d, {"seed": 0}, finished=False) for d in (done, lost, failed)]
    check_launched(runs, None, "the launcher failed: TerminatedWorkerError: killed")
    assert not (done / FAILED_FILE).exists()
    assert load_failure(failed) == {"complete": False, "kind": "error", "error": "ValueError: bad"}
    rec = load_failure(lost)
    assert rec is not None and rec["kind"] == "lost" and "TerminatedWorkerError" in rec["error"]
    with pytest.raises(ValueError, match="kind must be one of"):
        results.record_failure(lost, "x", kind="oops")


def test_successful_run_clears_an_old_failure(tmp_path: Path) -> None:
    results.record_failure(tmp_path, "old", kind="lost")
    res = results.RunResult(
        metrics={"path_rmse": 1.0}, steps=pd.DataFrame({"t": [0.0]}), arrays={"t": np.zeros(1)}
    )
    results.save_run(res, tmp_path)
    assert is_complete(tmp_path) and load_failure(tmp_path) is None


# -- batched runs ------------------------------------------------------------------------------


def _compare_sweeps(single: Path, batched: Path) -> int:
    n = 0
    for d in run_dirs(single):
        b = batched / d.name
        ma, mb = load_metrics(d), load_metrics(b)
        assert {k: v for k, v in ma.items() if k not in TIMING} == {
            k: v for k, v in mb.items() if k not in TIMING
        }, d.name
        sa = pd.read_csv(d / "steps.csv").drop(columns="step_time_ms")
        sb = pd.read_csv(b / "steps.csv").drop(columns="step_time_ms")
        pd.testing.assert_frame_equal(sa, sb)
        with np.load(d / "belief.npz") as za, np.load(b / "belief.npz") as zb:
            assert sorted(za.files) == sorted(zb.files)
            for k in za.files:
                np.testing.assert_array_equal(za[k], zb[k])
        oa = yaml.safe_load((d / ".hydra" / "overrides.yaml").read_text())
        ob = yaml.safe_load((b / ".hydra" / "overrides.yaml").read_text())
        assert oa == ob
        n += 1
    return n


def test_batched_runs_equal_single_runs(tmp_path: Path) -> None:
    over = [
        "particles=10,30",
        "resampler=systematic,multinomial",
        "seed=0,1",
        "dataset.seed=1,2",  # two datasets: each loaded once per batch, never mixed up
        *SMALL,
    ]
    single = sweep(tmp_path / "single", *over, cwd=tmp_path)
    assert single.returncode == 0, single.stderr
    batched = sweep(tmp_path / "batched", *over, "hydra.sweeper.runs_per_job=5", cwd=tmp_path)
    assert batched.returncode == 0, batched.stderr
    assert _compare_sweeps(tmp_path / "single", tmp_path / "batched") == 16
    specs = sorted((tmp_path / "batched" / ".batches").glob("*.json"))
    assert len(specs) == 4  # 16 runs in jobs of 5: 5, 5, 5, 1
    sizes = [len(json.loads(p.read_text())["runs"]) for p in specs]
    assert sizes == [5, 5, 5, 1]
    # runs of one dataset go together: the first 8 runs of the order are one dataset
    first = json.loads(specs[0].read_text())["runs"]
    assert len({json.dumps(r["config"]["dataset"], sort_keys=True) for r in first}) == 1
    # the report sees the 16 runs and not the batch jobs' own directories
    col = collect_runs(tmp_path / "batched")
    assert len(col.runs) == 16 and col.unfinished == []


def test_batch_records_a_failure_and_goes_on(tmp_path: Path) -> None:
    cfgs = []
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(REPO / "configs"), version_base="1.3"):
        for p in (10, 0, 20):
            c = compose("config", [f"particles={p}", *SMALL])
            cfgs.append(OmegaConf.to_container(c, resolve=True))
    runs = [
        PlannedRun((f"particles={c['particles']}",), tmp_path / f"r{i}", c, finished=False)  # type: ignore[index]
        for i, c in enumerate(cfgs)
    ]
    jobs = batch.write_batches(tmp_path, runs, per_job=3)
    assert len(jobs) == 1
    spec = jobs[0][0].removeprefix("+sweep_batch=")
    assert batch.run_batch(spec) == 1
    assert is_complete(tmp_path / "r0") and is_complete(tmp_path / "r2")
    fail = load_failure(tmp_path / "r1")
    assert fail is not None and fail["kind"] == "bad_input"
    assert yaml.safe_load((tmp_path / "r1" / ".hydra" / "overrides.yaml").read_text()) == [
        "particles=0"
    ]
    paths = write_report(tmp_path)
    assert paths.n_runs == 2 and "## Failed runs" in paths.markdown.read_text()


def test_bad_runs_per_job_is_one_line_exit_2(tmp_path: Path) -> None:
    for bad in ("0", "-3", "many"):
        proc = sweep(tmp_path / "s", "particles=10", f"hydra.sweeper.runs_per_job={bad}", *SMALL,
                     cwd=tmp_path)  # fmt: skip
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.strip() == (
            f"error: hydra.sweeper.runs_per_job must be an integer >= 1, got {bad!r}"
        )
    assert not (tmp_path / "s").exists()
