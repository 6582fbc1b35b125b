"""Every combination of estimator x resampler x extractor x motion x measurement runs and writes.

On a short simulated dataset (300 steps) every combination (resampler
and extractor where they apply: the PF) writes complete outputs with bounded errors.

The 300-step run drives the square in 30 s (up to ~1.8 m/s, four times the default run), which
is hard on a 100-particle PF: with the shipped lidar_frame sigma (0.02 m) it collapses onto one
particle and loses the robot with speed_state and imu_accel (ATE 12-70 m, measured). The PF
sweep therefore uses a PF-sized likelihood (sigma 0.1 m, the seed measurement's default) and a
speed random walk fast enough for this run (2 m/s per sqrt(s)); the Kalman filters run the
shipped defaults.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from estimators import extraction, resampling
from eval import wiring
from eval.runner import run

# The seed scenario's models (the others, e.g. unicycle/range_bearing, need other sensors).
MOTIONS = sorted(m for m in wiring.MOTIONS if wiring.MODEL_KINDS.get(m, "pylon") == "pylon")
MEASUREMENTS = sorted(
    m for m in wiring.MEASUREMENTS if wiring.MODEL_KINDS.get(m, "pylon") == "pylon"
)
PF_COMBOS = list(
    itertools.product(
        sorted(resampling.RESAMPLERS), sorted(extraction.EXTRACTORS), MOTIONS, MEASUREMENTS
    )
)
KF_COMBOS = list(itertools.product(["ekf", "ukf"], MOTIONS, MEASUREMENTS))


def config(estimator: str, motion: str, measurement: str, **over: Any) -> dict[str, Any]:
    motions = {
        "seed": {"name": "seed", "sigma_yaw": 0.024, "mean_speed": None},
        "speed_state": {
            "name": "speed_state",
            "sigma_speed": 0.5,
            "sigma_yaw": 0.024,
            "sigma_pos": 0.01,
        },
        "imu_accel": {
            "name": "imu_accel",
            "accel_var": [1.8373, 1.1991],
            "yaw_var": 5.8709e-4,
            "fixed_dt": None,
        },
    }
    measurements = {
        "seed": {"name": "seed", "sigma": 0.1, "landmark": None},
        "lidar_frame": {"name": "lidar_frame", "sigma": 0.02, "landmark": None},
    }
    cfg: dict[str, Any] = {
        # The lab's scripted run: the accuracy bounds below were set on it.
        "dataset": {"name": "sim", "seed": 1, "n_steps": 300, "profile": "fixed"},
        "estimator": {"name": estimator},
        "motion": motions[motion],
        "measurement": measurements[measurement],
        "particles": 100,
        "resample_threshold": None,
        "resampler": {"name": "systematic"},
        "extractor": {"name": "mean"},
        "start": {"kind": "known", "pose_std": [0.01, 0.01, 0.01]},
        "seed": 0,
        "output": {"plots": False, "snapshot_every": 100, "progress": False},
    }
    cfg.update(over)
    return cfg


def check_outputs(out: Path, n_steps: int = 300) -> dict[str, Any]:
    m = json.loads((out / "metrics.json").read_text())
    assert m["complete"] is True and m["n_steps"] == n_steps
    steps = pd.read_csv(out / "steps.csv")
    assert len(steps) == n_steps and np.isfinite(steps[["x", "y", "yaw"]].to_numpy()).all()
    assert (out / "belief.npz").stat().st_size > 0
    for key in ("path_rmse", "ate_rmse", "nees_mean", "nees_in_bounds", "step_time_mean_ms"):
        assert m[key] is not None and np.isfinite(m[key]), key
    return m


def test_every_kalman_combination(tmp_path: Path) -> None:
    ate = {}
    for est, motion, meas in KF_COMBOS:
        out = tmp_path / f"{est}-{motion}-{meas}"
        run(config(est, motion, meas), out)
        m = check_outputs(out)
        assert m["particles"] is None and m["mean_ess"] is None
        ate[(est, motion, meas)] = m["ate_rmse"]
    # Every model pair tracks: the seed scenario's raw lidar inversion alone is ~0.2 m.
    assert max(ate.values()) < 0.25, ate
    # The better models help every Kalman filter.
    for est in ("ekf", "ukf"):
        assert ate[(est, "speed_state", "lidar_frame")] < 0.6 * ate[(est, "seed", "seed")], ate


@pytest.mark.parametrize(("resampler", "extractor", "motion", "measurement"), PF_COMBOS)
def test_every_pf_combination(
    tmp_path: Path, resampler: str, extractor: str, motion: str, measurement: str
) -> None:
    cfg = config(
        "pf", motion, measurement, resampler={"name": resampler}, extractor={"name": extractor}
    )
    cfg["measurement"]["sigma"] = 0.1
    if motion == "speed_state":
        cfg["motion"]["sigma_speed"] = 2.0
    if motion == "imu_accel":
        # Its velocities are observed only through the positions: at 100 particles 3 of 10
        # runs lost the robot (measured); at 300, none of 10.
        cfg["particles"] = 300
    run(cfg, tmp_path)
    m = check_outputs(tmp_path)
    n = cfg["particles"]
    assert m["resampler"] == resampler and m["extractor"] == extractor and m["particles"] == n
    assert 1.0 <= m["mean_ess"] <= n
    # Known start: every model pair tracks the robot (measured: 0.10-0.59 m; the seed's motion
    # model is the worst on this fast run, speed_state and imu_accel the best).
    bound = 0.8 if motion == "seed" else 0.3
    assert m["ate_rmse"] < bound, m["ate_rmse"]


def test_resample_threshold_resamples_less(tmp_path: Path) -> None:
    run(config("pf", "seed", "seed"), tmp_path / "every")
    run(config("pf", "seed", "seed", resample_threshold=0.5), tmp_path / "half")
    every = pd.read_csv(tmp_path / "every" / "steps.csv")
    half = pd.read_csv(tmp_path / "half" / "steps.csv")
    assert every["resampled"].sum() == every["updated"].sum()
    assert 0 < half["resampled"].sum() < every["resampled"].sum()
    # It resamples exactly when the ESS fell below half the particles.
    updated = half["updated"].to_numpy()
    np.testing.assert_array_equal(
        half["resampled"].to_numpy()[updated], half["ess"].to_numpy()[updated] < 50.0
    )
