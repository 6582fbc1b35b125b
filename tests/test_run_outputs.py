"""What one run writes beside metrics.json: TUM trajectory files, RPE, diagnostics.png."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from composed import SIM, config

from eval import trajectory
from eval.results import load_run
from eval.runner import run


@pytest.fixture(scope="module")
def ekf_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ekf")
    run(config("estimator=ekf", *SIM), out)
    return out


def test_tum_files_hold_the_scored_estimate_and_the_truth(ekf_run: Path) -> None:
    res = load_run(ekf_run)
    t, est = trajectory.read_tum(ekf_run / "estimate.tum")
    assert len(t) == len(res.steps)
    # unaligned: the scored pose is the saved one (steps.csv rounds to 6 digits, belief.npz not)
    assert est == pytest.approx(res.arrays["pose"], abs=2e-6)
    t_gt, gt = trajectory.read_tum(ekf_run / "truth.tum")
    assert gt == pytest.approx(res.arrays["truth"], abs=2e-6)
    assert t_gt == pytest.approx(t, abs=1e-6)  # same stamps: evo associates them one to one


def test_rpe_sits_beside_the_ate_in_metrics_and_steps(ekf_run: Path) -> None:
    res = load_run(ekf_run)
    m, s = res.metrics, res.steps
    for col in ("rpe_trans_dist", "rpe_rot_dist", "rpe_trans_time", "rpe_rot_time"):
        assert col in s
    truth = res.arrays["truth"]
    ref = trajectory.rpe(res.arrays["t"], res.arrays["pose"], truth, 1.0, "m")
    assert s["rpe_trans_dist"].to_numpy() == pytest.approx(ref.trans, nan_ok=True, abs=1e-5)
    rmse = math.sqrt(np.nanmean(ref.trans**2))
    assert m["rpe_dist_trans_rmse"] == pytest.approx(rmse, rel=1e-4)
    assert m["rpe_distance_m"] == 1.0 and m["rpe_time_s"] == 1.0 and m["aligned"] is False
    # drift over 1 m windows is smaller than the error accumulated against the truth
    assert 0 < m["rpe_dist_trans_rmse"] < 1.0 and m["ate_rmse"] > 0


def test_diagnostics_png_is_written_with_the_plots(ekf_run: Path) -> None:
    png = ekf_run / "diagnostics.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 30_000


def test_alignment_removes_a_rigid_offset_of_the_frames(tmp_path: Path) -> None:
    # the estimate of a run is scored against a truth moved by a rigid transform: aligned,
    # the ATE is that of the unmoved run; not aligned, it is large
    from datasets.types import Episode
    from eval import wiring

    cfg = config("estimator=ekf", *SIM)
    base = run(cfg, tmp_path / "plain").metrics
    episode = wiring.build_dataset(cfg["dataset"])
    assert isinstance(episode, Episode) and episode.truth is not None
    moved = trajectory.SE2(0.3, np.array([4.0, -1.0]))
    from eval.runner import trajectory_scoring

    pose = load_run(tmp_path / "plain").steps[["x", "y", "yaw"]].to_numpy()
    shifted = moved.apply(pose)
    aligned = trajectory_scoring(
        {**cfg, "evaluation": {"align": True}}, episode, episode.t, shifted
    )
    assert aligned.metrics["aligned"] is True
    assert aligned.pose[:, :2] == pytest.approx(
        trajectory.SE2(0.0, np.zeros(2)).apply(
            trajectory.umeyama_se2(pose[:, :2], episode.truth[:, :2]).apply(pose)
        )[:, :2],
        abs=1e-6,
    )
    err = np.linalg.norm(aligned.pose[:, :2] - episode.truth[:, :2], axis=1)
    assert math.sqrt(np.mean(err**2)) <= base["ate_rmse"] + 1e-9


def test_no_truth_no_truth_file_and_null_rpe(tmp_path: Path) -> None:
    from datasets.csv_format import write_csv
    from datasets.simulate import SimConfig, simulate_table

    data, scenario = simulate_table(SimConfig(n_steps=300), seed=1)
    data = {k: v for k, v in data.items() if not k.startswith("true_")}
    write_csv(tmp_path / "log.csv", data, scenario)
    out = tmp_path / "run"
    m = run(
        config(
            "estimator=ekf",
            "dataset=csv",
            f"dataset.path={tmp_path / 'log.csv'}",
            "start=known",
            "output.plots=false",
        ),
        out,
    ).metrics
    assert (out / "estimate.tum").exists() and not (out / "truth.tum").exists()
    assert m["rpe_dist_trans_rmse"] is None and m["ate_rmse"] is None
