"""The Python API: the CLI's config and numbers, in memory, nothing written unless asked."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from clitools import run_many

from eval import api
from eval.overrides import OverrideError
from eval.wiring import ConfigError

OVERRIDES = [
    ["estimator=pf", "particles=150", "dataset=sim", "dataset.n_steps=400", "seed=3"],
    ["estimator=ukf", "start=known", "dataset=sim", "dataset.n_steps=400"],
]


def test_api_gives_the_clis_numbers(tmp_path: Path) -> None:
    cli_dirs = [tmp_path / f"cli{i}" for i in range(len(OVERRIDES))]
    procs = run_many(
        [
            [*o, f"hydra.run.dir={d}", "output.plots=false"]
            for o, d in zip(OVERRIDES, cli_dirs, strict=True)
        ],
        tmp_path,
    )
    for overrides, d, proc in zip(OVERRIDES, cli_dirs, procs, strict=True):
        assert proc.returncode == 0, proc.stderr
        cli = json.loads((d / "metrics.json").read_text())
        out = api.run(overrides)
        for key in ("path_rmse", "ate_rmse", "heading_rmse", "nees_mean", "n_updates"):
            assert out.metrics[key] == cli[key], key
        assert out.config == {**cli["config"], "output": out.config["output"]}
        steps = pd.read_csv(d / "steps.csv")  # written with 6 significant digits
        np.testing.assert_allclose(out.steps["x"], steps["x"], rtol=1e-5, atol=1e-6)


def test_api_writes_nothing_and_returns_the_belief(tmp_path: Path) -> None:
    before = set(Path.cwd().iterdir())
    out = api.run(
        ["particles=50", "dataset=sim", "dataset.n_steps=300", "output.snapshot_every=100"]
    )
    assert set(Path.cwd().iterdir()) == before
    assert sorted(out.snapshots) == [0, 100, 200, 299]
    snap = out.snapshots[100]
    assert snap.particles is not None and snap.particles.shape == (50, 3)
    assert snap.weights is not None and abs(float(snap.weights.sum()) - 1.0) < 1e-9
    assert len(out.steps) == 300 and out.filter.means.shape == (300, 3)
    assert out.path_rmse == out.metrics["path_rmse"] and out.path_rmse is not None
    saved = out.save(tmp_path / "run")
    assert json.loads((saved / "metrics.json").read_text())["path_rmse"] == out.path_rmse


def test_a_config_dict_can_be_edited_and_run() -> None:
    cfg = api.config(["estimator=ukf", "start=known", "dataset=sim", "dataset.n_steps=300"])
    assert cfg["estimator"] == {
        "_target_": "estimators.ukf.UKF",
        "name": "ukf",
        "alpha": 1.0,
        "beta": 2.0,
        "kappa": 0.0,
    }
    a = api.run(cfg)
    cfg["estimator"]["alpha"] = 0.5
    b = api.run(cfg)
    assert a.config["estimator"]["alpha"] == 1.0 and b.config["estimator"]["alpha"] == 0.5
    assert a.path_rmse != b.path_rmse


def test_api_errors_are_the_clis() -> None:
    with pytest.raises(OverrideError, match="did you mean 'particles'"):
        api.config(["partcles=10"])
    cfg = api.config(["dataset=sim", "dataset.n_steps=300"])
    cfg["motion"]["sigma_yaw"] = -1.0
    with pytest.raises(ConfigError, match=r"motion\.sigma_yaw must be >= 0 rad"):
        api.run(cfg)
    with pytest.raises(TypeError, match="list of strings"):
        api.config("estimator=pf")  # type: ignore[arg-type]


def test_seed_models_in_python_need_no_hand_computed_speed() -> None:
    """eq. (2)'s mean speed is computed for the user when the config leaves it null."""
    from eval import wiring

    cfg = api.config(["dataset=sim", "dataset.n_steps=300"])
    assert cfg["motion"]["mean_speed"] is None
    ep = wiring.build_dataset(cfg["dataset"])
    motion = wiring.build_motion(cfg["motion"], ep)
    expected = ep.scenario.path_length / (ep.n_steps * ep.nominal_dt)
    assert motion.mean_speed == pytest.approx(expected, rel=1e-12)  # type: ignore[attr-defined]


@pytest.mark.skipif(os.name != "posix", reason="POSIX paths")
def test_api_runs_a_users_config_dir(tmp_path: Path) -> None:
    (tmp_path / "resampler").mkdir()
    (tmp_path / "resampler" / "mine.yaml").write_text(
        "_target_: estimators.resampling.systematic\nname: mine\n"
    )
    out = api.run(
        ["resampler=mine", "particles=50", "dataset=sim", "dataset.n_steps=300"],
        config_dir=tmp_path,
    )
    assert out.metrics["resampler"] == "mine"
