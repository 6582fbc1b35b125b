"""End to end: `python -m eval` as a user runs it, on small simulated data."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from datasets.csv_format import write_csv
from datasets.simulate import SimConfig, simulate_table

REPO = Path(__file__).resolve().parents[1]


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run(
        [sys.executable, "-m", "eval", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture(scope="module")
def small_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("data")
    data, scenario = simulate_table(SimConfig(n_steps=400), seed=2)
    write_csv(d / "small.csv", data, scenario)
    return d / "small.csv"


def test_cli_writes_outputs_with_bounded_rmse(tmp_path: Path, small_csv: Path) -> None:
    out = tmp_path / "run"
    proc = run_cli(
        "estimator=pf",
        "particles=300",
        "seed=1",
        "start=known",
        "dataset=csv",
        f"dataset.path={small_csv}",
        f"hydra.run.dir={out}",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert "path RMSE" in proc.stdout
    m = json.loads((out / "metrics.json").read_text())
    for key in ("path_rmse", "ate_rmse", "runtime_s", "n_steps", "estimator", "particles", "seed"):
        assert key in m
    assert m["complete"] is True
    assert (
        m["pf_path"] == "compiled"
        and m["estimator"] == "pf"
        and m["particles"] == 300
        and m["seed"] == 1
        and m["n_steps"] == 400
    )
    assert 0.0 < m["path_rmse"] < 0.35
    assert 0.0 < m["ate_rmse"] < 0.4
    steps = pd.read_csv(out / "steps.csv")
    assert len(steps) == 400
    for col in ("t", "x", "y", "yaw", "path_error", "running_rmse", "ate_error", "ess"):
        assert col in steps
    assert steps["running_rmse"].iloc[-1] == pytest.approx(m["path_rmse"], rel=1e-4)
    for png in ("trajectory.png", "error.png"):
        assert (out / png).stat().st_size > 10_000


def test_cli_same_config_same_output(tmp_path: Path, small_csv: Path) -> None:
    outs = []
    for name in ("a", "b"):
        out = tmp_path / name
        proc = run_cli(
            "particles=100",
            "seed=5",
            "output.plots=false",
            "dataset=csv",
            f"dataset.path={small_csv}",
            f"hydra.run.dir={out}",
            cwd=tmp_path,
        )
        assert proc.returncode == 0, proc.stderr
        outs.append((out / "steps.csv").read_text())
    a, b = (pd.read_csv(pd.io.common.StringIO(t)) for t in outs)
    pd.testing.assert_frame_equal(a.drop(columns="step_time_ms"), b.drop(columns="step_time_ms"))


def test_cli_malformed_dataset_exit_2_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text(
        "t,yaw,lidar_x,lidar_y,gps_x,gps_y,accel_x,accel_y\n0,0,1,2,0,0,0,0\n0.1,x,1,2,0,0,0,0\n"
    )
    out = tmp_path / "run"
    proc = run_cli("dataset=csv", f"dataset.path={bad}", f"hydra.run.dir={out}", cwd=tmp_path)
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert str(bad) in lines[0] and "line 3" in lines[0] and "'yaw'" in lines[0]
    assert "Traceback" not in proc.stderr
    assert not (out / "metrics.json").exists()


def test_cli_missing_file_and_bad_particles(tmp_path: Path) -> None:
    proc = run_cli(
        "dataset=csv",
        f"dataset.path={tmp_path / 'none.csv'}",
        f"hydra.run.dir={tmp_path / 'r'}",
        cwd=tmp_path,
    )
    assert proc.returncode == 2 and "no such file" in proc.stderr and "Traceback" not in proc.stderr
    proc = run_cli("particles=0", f"hydra.run.dir={tmp_path / 'r2'}", cwd=tmp_path)
    assert proc.returncode == 2 and "particles must be" in proc.stderr
    assert not (tmp_path / "r2" / "metrics.json").exists()
