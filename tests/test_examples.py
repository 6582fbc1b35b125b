"""examples/: a user's motion model and estimator run through the CLI, one sweep and its report
beside the built-ins, and the API notebook script; from the examples folder, as a user would."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from clitools import REPO, cli_env

EXAMPLES = REPO / "examples"


@pytest.mark.slow
def test_examples_sweep_and_report(tmp_path: Path) -> None:
    sweep = tmp_path / "sweep"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "eval",
            "--config-dir",
            "configs",
            "-m",
            "experiment=pf_seed,pf_gaussian_speed,ekf_gaussian_speed,my_filter",
            "particles=100",
            "dataset=sim",
            "dataset.n_steps=400",
            "output.plots=false",
            f"hydra.sweep.dir={sweep}",
        ],
        cwd=EXAMPLES,
        env=cli_env(),
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    assert (sweep / "report.html").is_file() and (sweep / "report.md").is_file()
    runs = pd.read_csv(sweep / "results.csv")
    rows = {(r.estimator, r.motion) for r in runs.itertuples()}
    assert rows == {
        ("pf", "seed"),
        ("pf", "gaussian_speed"),
        ("ekf", "gaussian_speed"),
        ("my_filter", "seed"),
    }
    assert runs["path_rmse"].between(0, 2).all()
    assert (runs["version"] == runs["version"].iloc[0]).all()
    table = (sweep / "report.md").read_text()
    assert "| my_filter |" in table and "gaussian_speed / seed" in table
    # the report command reads the same saved runs again
    again = subprocess.run(
        [sys.executable, "-m", "eval.report", str(sweep)],
        cwd=tmp_path,
        env=cli_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert again.returncode == 0, again.stderr
    assert "report of 4 runs" in again.stdout


@pytest.mark.slow
def test_the_users_parts_on_the_command_line(tmp_path: Path) -> None:
    from clitools import run_many

    procs = run_many(
        [
            [
                "motion._target_=my_models.GaussianSpeedMotion",
                "motion.sigma_speed=0.2",
                "particles=100",
                "dataset=sim",
                "dataset.n_steps=400",
                f"hydra.run.dir={tmp_path / 'motion'}",
                "output.plots=false",
            ],
            [
                "estimator=submission",
                "estimator.path=my_filter.py",
                "dataset=sim",
                "dataset.n_steps=400",
                f"hydra.run.dir={tmp_path / 'submission'}",
                "output.plots=false",
            ],
            [
                "motion._target_=my_models.GaussianSpeedMotion",
                "motion.sigma_speed=-1",
                f"hydra.run.dir={tmp_path / 'bad'}",
            ],
        ],
        EXAMPLES,
    )
    assert procs[0].returncode == 0 and procs[1].returncode == 0, procs[0].stderr + procs[1].stderr
    import json

    motion = json.loads((tmp_path / "motion" / "metrics.json").read_text())
    assert motion["config"]["motion"] == {
        "_target_": "my_models.GaussianSpeedMotion",
        "sigma_speed": 0.2,
        "name": "GaussianSpeedMotion",
    }
    assert motion["motion"] == "GaussianSpeedMotion"
    sub = json.loads((tmp_path / "submission" / "metrics.json").read_text())
    assert sub["estimator"] == "submission" and 0 < sub["path_rmse"] < 1
    assert procs[2].returncode == 2 and "sigmas must be >= 0" in procs[2].stderr


@pytest.mark.slow
def test_api_notebook_script_runs(tmp_path: Path) -> None:
    env = {**cli_env(), "API_TOUR_PARTICLES": "100", "API_TOUR_SAVE": str(tmp_path / "saved")}
    proc = subprocess.run(
        [sys.executable, "api_tour.py"],
        cwd=EXAMPLES,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    assert "my_filter" in proc.stdout and "UKF  path RMSE" in proc.stdout
    assert (tmp_path / "saved" / "metrics.json").is_file()
    assert not list(EXAMPLES.glob("outputs"))  # the API wrote nothing else
    assert os.listdir(tmp_path) == ["saved"]
