"""The real datasets in ../shared/data: loaders (hand-checked rows, time bases, frames) and
end-to-end bounds. These run in CI (shared_data fails there if the data is missing)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import shared_data

from datasets.e205 import gps_to_local, load_e205
from datasets.mrclam import MrclamOptions, load_mrclam
from datasets.types import DatasetError
from eval.runner import run
from models.frames import lidar_to_global

E205 = "hmc_e205_pylon_square"
RUN1 = "2020_2_26__16_59_7_filtered.csv"
RUN2 = "2020_2_26__17_21_59_filtered.csv"
MRCLAM = "MRCLAM_Dataset6"


# -- E205 --------------------------------------------------------------------------------------


def test_e205_first_rows_time_base_and_frames() -> None:
    ep = load_e205(shared_data(E205, RUN1))
    assert ep.n_steps == 815 and ep.kind == "pylon" and ep.truth is None
    np.testing.assert_allclose(ep.measurements[0], [[5.027018, 4.750492]])
    # Packed stamps: rows 2 and 3 come 0.399 s and 0.401 s later (1.024 ms float rounding),
    # row 7 0.1 s after row 6; the run lasts 83.9 s.
    np.testing.assert_allclose(ep.t[:3], [0.0, 0.399360, 0.800768], atol=1e-9)
    assert ep.dt[6] == pytest.approx(0.1, abs=1.1e-3)
    assert ep.t[-1] == pytest.approx(83.9, abs=0.01)
    assert np.all(ep.dt[1:] > 0) and np.mean(np.abs(ep.dt[1:] - 0.1) < 2e-3) > 0.95
    assert ep.nominal_dt == 0.1
    # Compass: row 6 reads 359.9375 deg clockwise = +0.0625 deg counter-clockwise.
    assert np.asarray(ep.controls)[5, 0] == pytest.approx(np.deg2rad(0.0625))
    np.testing.assert_allclose(np.asarray(ep.controls)[5, 1:], [0.18, 0.0])
    # The first lidar reading at yaw 0 puts the robot at the origin: the pylon is 5 m right
    # and 5 m ahead (within the cart's first-row offset of a few cm).
    pos = ep.scenario.landmarks[0] - lidar_to_global(ep.measurements[0][0], 0.0)
    np.testing.assert_allclose(pos, [0.25, 0.03], atol=0.01)
    # GPS: first fix at the origin; the path spans about -0.7..10.5 m east, -10.6..0 m north.
    assert ep.gps is not None
    np.testing.assert_allclose(ep.gps[0], [0.0, 0.0])
    assert -1.0 < ep.gps[:, 0].min() < -0.5 and 9.5 < ep.gps[:, 0].max() < 11.0
    assert -11.0 < ep.gps[:, 1].min() < -10.0


def test_e205_fixed_time_base_and_second_run() -> None:
    ep = load_e205(shared_data(E205, RUN1), time_base="fixed")
    np.testing.assert_allclose(ep.dt[1:], 0.1)
    ep2 = load_e205(shared_data(E205, RUN2))
    assert ep2.n_steps == 707 and ep2.t[-1] == pytest.approx(73.3, abs=0.01)


def test_gps_projection_hand_value() -> None:
    # 1e-5 deg of latitude is R * 1e-5 * pi / 180 = 1.1132 m north.
    xy = gps_to_local(np.array([34.0, 34.00001]), np.array([-117.0, -117.0]))
    np.testing.assert_allclose(xy[1], [0.0, 6.3781e6 * np.deg2rad(1e-5)], rtol=1e-9)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("X,Y,Z,Time Stamp,Latitude,Longitude,Yaw,Pitch,Roll,AccelX,AccelY,AccelZ,\n", "header"),
        ("t,yaw,lidar_x,lidar_y,gps_x,gps_y,accel_x,accel_y\n0,0,1,2,0,0,0,0\n", "fields"),
        ("1,2,3,4,5,6,7,8,9,10,11,12\n", "trailing comma"),
        ("1,2,3,4,5,6,7,8,9,10,11,12,\n1,2,3,4,5,6,7,8,9,10,x,12,\n", "line 2, column 11"),
        ("1,2,3,4,5,6,7,8,9,10,11,12,\n1,2,3,4,5,6,7,8,9,10,11,12,\n", "does not increase"),
        ("", "empty file"),
    ],
)
def test_e205_rejects_other_formats_with_one_line(tmp_path: Path, text: str, message: str) -> None:
    p = tmp_path / "log.csv"
    p.write_text(text)
    with pytest.raises(DatasetError, match=message) as info:
        load_e205(p)
    assert "\n" not in str(info.value) and str(p) in str(info.value)


# -- MRCLAM ------------------------------------------------------------------------------------


def test_mrclam_robot1_first_rows_barcodes_and_time_base() -> None:
    ep = load_mrclam(shared_data(MRCLAM), robot=1, options=MrclamOptions(duration=60.0))
    assert ep.kind == "odometry_range_bearing" and ep.scenario.expected_path is None
    assert ep.scenario.landmark_ids == tuple(range(6, 21))
    np.testing.assert_allclose(ep.scenario.landmarks[0], [0.58831396, -4.28264845])
    # Step 0: the first odometry time, 12.053 s after the first ground-truth time.
    assert ep.t[0] == pytest.approx(1248444187.156 - 1248444175.103, abs=1e-6)
    np.testing.assert_allclose(ep.scenario.start_pose, [1.412712, -3.890818, 2.272], atol=1e-5)
    # 1248444189.599: barcode 14 is robot 2 (dropped), barcode 90 is subject 15 = index 9.
    k = next(i for i, m in enumerate(ep.measurements) if len(m))
    assert ep.t[k] == pytest.approx(1248444189.599 - 1248444175.103, abs=1e-6)
    np.testing.assert_allclose(ep.measurements[k], [[9.0, 6.758, -0.005]])
    # The odometry before it: one held command (0.086 m/s, -0.398 rad/s), cut at the steps.
    np.testing.assert_allclose(ep.controls[1][:, 1:], [[0.086, -0.398]])
    for c, dt in zip(ep.controls[1:], ep.dt[1:], strict=True):
        assert c[:, 0].sum() == pytest.approx(dt, abs=1e-9)
    assert np.diff(ep.t).max() <= 0.5 + 1e-9
    assert ep.t[-1] - ep.t[0] == pytest.approx(60.0)
    # Every row names a landmark (0..14); no robot and no unknown barcode survives.
    rows = np.concatenate([m for m in ep.measurements if len(m)])
    assert set(np.unique(rows[:, 0])) <= set(range(15))


def test_mrclam_truth_interpolation_and_truncation() -> None:
    ep = load_mrclam(shared_data(MRCLAM), robot=1)
    assert ep.truth is not None and np.all(np.isfinite(ep.truth))
    # Robot1's truth ends at 1248444946.976: the run is truncated there.
    assert ep.t[-1] == pytest.approx(1248444946.976 - 1248444175.103, abs=1e-6)
    assert np.all((ep.truth[:, 2] >= -np.pi) & (ep.truth[:, 2] < np.pi))
    kept = sum(len(m) for m in ep.measurements)
    assert kept + int(ep.extras["n_dropped_rows"][0]) <= 1942
    full = load_mrclam(
        shared_data(MRCLAM), robot=1, options=MrclamOptions(truncate_to_truth=False, duration=800)
    )
    assert full.truth is not None and np.isnan(full.truth[-1, 0])
    # Robot 3 has duplicated odometry stamps: segments stay non-negative and sum to dt.
    ep3 = load_mrclam(shared_data(MRCLAM), robot=3, options=MrclamOptions(duration=120.0))
    for c, dt in zip(ep3.controls[1:], ep3.dt[1:], strict=True):
        assert np.all(c[:, 0] >= 0) and c[:, 0].sum() == pytest.approx(dt, abs=1e-9)


def test_mrclam_bad_folder_and_robot(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no such file"):
        load_mrclam(tmp_path, robot=1)
    with pytest.raises(DatasetError, match="robot must be one of"):
        load_mrclam(shared_data(MRCLAM), robot=7)
    (tmp_path / "Barcodes.dat").write_text("# header\n1 5 extra\n")
    with pytest.raises(DatasetError, match="line 2: 3 fields, expected 2"):
        load_mrclam(tmp_path, robot=1)


# -- end to end --------------------------------------------------------------------------------


def _cfg(dataset: dict[str, Any], **over: Any) -> dict[str, Any]:
    cfg: dict[str, Any] = {
        "dataset": dataset,
        "estimator": {"name": "pf"},
        "motion": {"name": "seed", "sigma_yaw": 0.024, "mean_speed": None},
        "measurement": {"name": "seed", "sigma": 0.1, "landmark": None},
        "resampler": {"name": "multinomial"},
        "extractor": {"name": "max_weight"},
        "start": {"kind": "unknown", "margin": 1.0, "yaw_std": 0.0},
        "particles": 1000,
        "seed": 0,
        "resample_threshold": None,
        "output": {"plots": False, "snapshot_every": 0, "progress": False},
    }
    cfg.update(over)
    return cfg


def test_report_pf_reproduces_on_the_lab_log(tmp_path: Path) -> None:
    """The seed configuration on 16_59_7: the report's 0.2041 m within 0.03 m (3 seeds)."""
    ds = {"name": "e205", "path": str(shared_data(E205, RUN1))}
    rmse = []
    for seed in range(3):
        m = run(_cfg(ds, seed=seed), tmp_path / str(seed)).metrics
        assert m["ate_rmse"] is None and m["mean_log_likelihood"] is not None
        rmse.append(m["path_rmse"])
    assert abs(np.mean(rmse) - 0.2041) < 0.03, rmse


MRCLAM_PF = {
    "motion": {"name": "unicycle"},
    "measurement": {"name": "range_bearing", "landmarks": None},
    "resampler": {"name": "systematic"},
    "extractor": {"name": "mean"},
    "resample_threshold": 0.5,
    "start": {"kind": "known"},
}


def test_mrclam_robot1_pf_meets_the_targets(tmp_path: Path) -> None:
    ds = {"name": "mrclam", "root": str(shared_data(MRCLAM)), "robot": 1}
    m = run(_cfg(ds, particles=500, **MRCLAM_PF), tmp_path).metrics
    assert m["path_rmse"] is None
    assert m["ate_rmse"] <= 0.20
    assert m["heading_rmse"] <= 0.15
    assert m["ate_time_above_0_5m"] <= 0.15
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["path_rmse"] is None and saved["complete"] is True


def test_mrclam_robot3_outliers_are_absorbed(tmp_path: Path) -> None:
    ds = {"name": "mrclam", "root": str(shared_data(MRCLAM)), "robot": 3, "duration": 300.0}
    m = run(_cfg(ds, particles=300, **MRCLAM_PF), tmp_path).metrics
    assert m["ate_rmse"] <= 0.30 and m["recoveries"] == 0


def test_cli_runs_every_estimator_on_mrclam_and_rejects_a_wrong_file(tmp_path: Path) -> None:
    from test_cli import run_cli

    root = shared_data(MRCLAM)
    for est in ("pf", "ekf", "ukf"):
        out = tmp_path / est
        proc = run_cli(
            "dataset=mrclam",
            f"dataset.root={root}",
            "dataset.duration=120",
            "motion=unicycle",
            "measurement=range_bearing",
            "start=known",
            f"estimator={est}",
            "particles=200",
            "output.plots=" + ("true" if est == "ekf" else "false"),
            f"hydra.run.dir={out}",
            cwd=tmp_path,
        )
        assert proc.returncode == 0, proc.stderr
        assert "n/a (no expected path)" in proc.stdout
        m = json.loads((out / "metrics.json").read_text())
        assert m["path_rmse"] is None and 0.0 < m["ate_rmse"] < 0.3
    assert (tmp_path / "ekf" / "trajectory.png").stat().st_size > 10_000
    proc = run_cli(
        "dataset=e205",
        f"dataset.path={root / 'Barcodes.dat'}",
        f"hydra.run.dir={tmp_path / 'x'}",
        cwd=tmp_path,
    )
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and "E205" in lines[0], proc.stderr
    assert not (tmp_path / "x" / "metrics.json").exists()


def test_mrclam_robot1_unknown_start_converges(tmp_path: Path) -> None:
    """N = 1000 from a uniform prior over the area and yaw: under 0.5 m for 10 s within 150 s
    (seed 0; seeds 0-4 measured 5, 97, 3, 107 and 37 s)."""
    ds = {"name": "mrclam", "root": str(shared_data(MRCLAM)), "robot": 1, "duration": 250.0}
    cfg = _cfg(ds, **{**MRCLAM_PF, "start": {"kind": "unknown", "margin": 0.0, "yaw_std": 0.0}})
    m = run(cfg, tmp_path).metrics
    assert m["converged_after_s"] is not None and m["converged_after_s"] <= 150.0


def test_lab3_ekf_reproduces_on_both_lab_logs(tmp_path: Path) -> None:
    """experiment=lab3_ekf (the preset, spelled out): 0.20 m within 0.02 m on 16_59_7;
    the independent re-implementation measured 0.2025 m and 0.230 m (deterministic)."""
    expected = {RUN1: 0.2025, RUN2: 0.230}
    for name, value in expected.items():
        ds = {"name": "e205", "path": str(shared_data(E205, name))}
        cfg = _cfg(
            ds,
            estimator={"name": "ekf"},
            motion={
                "name": "imu_accel",
                "accel_var": [1.8373, 1.1991],
                "yaw_var": 5.8709e-4,
                "fixed_dt": 0.1,
            },
            measurement={"name": "seed", "sigma": 0.0075, "landmark": None},
            start={"kind": "known", "pose_std": [1.0, 1.0, 1.0]},
        )
        m = run(cfg, tmp_path / name).metrics
        assert m["path_rmse"] == pytest.approx(value, abs=1e-3)
        # Truth-free: the NIS says this EKF is over-confident (lidar sigma 7.5 mm).
        assert m["nis_mean_per_dof"] > 5.0


def test_e205_gps_trails_the_lidar_by_about_7_s() -> None:
    """Measured quirk: the GPS fix logged at t was taken ~7 s earlier (gps_lag shifts it)."""
    raw = load_e205(shared_data(E205, RUN1))
    lagged = load_e205(shared_data(E205, RUN1), gps_lag=7.25)
    assert raw.gps is not None and lagged.gps is not None
    k = int(np.searchsorted(raw.t, 20.0))
    j = int(np.searchsorted(raw.t, raw.t[k] + 7.25))
    assert np.linalg.norm(lagged.gps[k] - raw.gps[j]) < 0.5  # read 7.25 s later (interpolated)
    yaw = np.asarray(raw.controls)[:, 0]
    inv = np.array([lidar_to_global(m[0], y) for m, y in zip(raw.measurements, yaw, strict=True)])
    inv = raw.scenario.landmarks[0] - inv

    def rms(gps: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum((inv - gps) ** 2, axis=1))))

    # 1.13 m over the whole run (the last fix is held for the final 7 s), 3.6 m as logged.
    assert rms(raw.gps) > 3.0 and rms(lagged.gps) < 1.2
    with pytest.raises(DatasetError, match="gps_lag"):
        load_e205(shared_data(E205, RUN1), gps_lag=-1.0)
