"""EKF and UKF: hand-computed updates, angle wrapping, sequential rows, missed detections, runs."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from datasets.types import Episode
from estimators import Prior, run_filter
from estimators.base import Estimator
from estimators.ekf import EKF
from estimators.run import FilterResult
from estimators.ukf import UKF
from eval import metrics, wiring
from eval.runner import make_rng
from models import SeedMotion, SeedPylonMeasurement
from models.base import POSE_SPACE, FloatArray, GaussianMeasurementModel, StateSpace
from models.errors import EstimationError
from models.frames import global_to_lidar

KALMAN = (EKF, UKF)


@dataclass(frozen=True, kw_only=True)
class CompassMeasurement(GaussianMeasurementModel):
    """A yaw-only measurement (an angle in measurement space) for the wrapping tests."""

    sigma: float = 0.1
    state_space: StateSpace = POSE_SPACE
    dim: int = 1
    angle_indices: tuple[int, ...] = (0,)

    def predict(self, states: FloatArray, row: FloatArray) -> FloatArray:
        return np.asarray(states[:, 2:3])

    def jacobian(self, state: FloatArray, row: FloatArray) -> FloatArray:
        return np.array([[0.0, 0.0, 1.0]])

    def noise_cov(self, row: FloatArray) -> FloatArray:
        return np.array([[self.sigma**2]])


def lidar_row(offset: tuple[float, float], yaw: float) -> FloatArray:
    """The lidar reading of a pylon at global ``offset`` from a robot with heading ``yaw``."""
    return np.asarray(global_to_lidar(np.array([offset]), yaw))


@pytest.mark.parametrize("cls", KALMAN)
def test_one_step_hand_computed(cls: type) -> None:
    # Stationary robot (V = 0): predict keeps the position, yaw := compass with variance 0.01.
    # Prior position variance 1, measurement variance 1 per axis: posterior halfway, var 0.5.
    kf = cls(
        motion=SeedMotion(mean_speed=0.0, sigma_yaw=0.1),
        measurement=SeedPylonMeasurement(landmark=(5.0, -5.0), sigma=1.0),
    )
    kf.reset(Prior(kind="known", pose=np.zeros(3), pose_std=(1.0, 1.0, 0.5)), make_rng(0))
    # The reading says the pylon is at offset (4, -6), i.e. the robot is at (1, 1).
    out = kf.step(0.1, np.array([0.0, 0.0, 0.0]), lidar_row((4.0, -6.0), 0.0))
    np.testing.assert_allclose(out.mean, [0.5, 0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(out.cov, np.diag([0.5, 0.5, 0.01]), atol=1e-12)
    # y = (4, -6) - (5, -5) = (-1, -1), S = 2 I: log N = -0.5 * (1/2 + 1/2) - log(2 pi * 2).
    assert out.log_likelihood == pytest.approx(-0.5 - np.log(4 * np.pi), abs=1e-12)
    assert out.updated and np.isnan(out.ess)
    snap = kf.snapshot()
    assert snap.particles is None and snap.mean is not None and snap.cov is not None
    np.testing.assert_allclose(snap.mean, out.mean)


@pytest.mark.parametrize("cls", KALMAN)
def test_missed_detection_skips_the_update(cls: type) -> None:
    kf = cls(motion=SeedMotion(mean_speed=0.5, sigma_yaw=0.05), measurement=SeedPylonMeasurement())
    kf.reset(Prior(kind="known", pose=np.array([1.0, 2.0, 0.0])), make_rng(0))
    out = kf.step(0.1, np.array([0.2, 0.0, 0.0]), np.empty((0, 2)))
    assert not out.updated and np.isnan(out.log_likelihood)
    # The mean is the motion model's prediction: moved 0.05 m east (old yaw), yaw = compass.
    # (The UKF averages cos(yaw) over its sigma points: 0.05 (1 - 0.01^2 / 2), 2.5e-6 less.)
    np.testing.assert_allclose(out.mean, [1.05, 2.0, 0.2], atol=1e-9 if cls is EKF else 3e-6)


@pytest.mark.parametrize("cls", KALMAN)
def test_two_rows_equal_one_row_with_half_the_variance(cls: type) -> None:
    def run(sigma: float, rows: FloatArray) -> Any:
        kf = cls(
            motion=SeedMotion(mean_speed=0.0, sigma_yaw=0.1),
            measurement=SeedPylonMeasurement(sigma=sigma),
        )
        kf.reset(Prior(kind="known", pose=np.zeros(3), pose_std=(0.3, 0.4, 0.1)), make_rng(0))
        return kf.step(0.1, np.zeros(3), rows)

    row = lidar_row((4.6, -5.3), 0.0)
    two = run(0.2, np.vstack([row, row]))
    one = run(0.2 / np.sqrt(2.0), row)
    np.testing.assert_allclose(two.mean, one.mean, atol=1e-12)
    np.testing.assert_allclose(two.cov, one.cov, atol=1e-12)


@pytest.mark.parametrize("cls", KALMAN)
def test_yaw_residual_wraps_across_pi(cls: type) -> None:
    # Predicted yaw pi - 0.05 (var 0.01), measured -pi + 0.05 (var 0.01): 0.1 rad apart across
    # the wrap, so the posterior is at +-pi with variance 0.005 (not near 0, not inflated).
    kf = cls(
        motion=SeedMotion(mean_speed=0.0, sigma_yaw=0.1), measurement=CompassMeasurement(sigma=0.1)
    )
    kf.reset(Prior(kind="known", pose=np.zeros(3)), make_rng(0))
    out = kf.step(0.1, np.array([np.pi - 0.05, 0.0, 0.0]), np.array([[-np.pi + 0.05]]))
    assert abs(abs(out.mean[2]) - np.pi) < 1e-9
    assert -np.pi <= out.mean[2] < np.pi
    assert out.cov[2, 2] == pytest.approx(0.005, rel=1e-9)


def test_ukf_sigma_point_mean_is_circular() -> None:
    # A heading uncertain by 0.3 rad around pi, driven forward: the sigma points straddle +-pi.
    # A naive (linear) mean of their yaws would be near 0; the circular one stays near pi.
    @dataclass(frozen=True, kw_only=True)
    class KeepYaw(SeedMotion):
        def mean(self, states: FloatArray, control: FloatArray, dt: float) -> FloatArray:
            out = np.array(states, dtype=np.float64)
            out[:, 0] += self.mean_speed * np.cos(states[:, 2]) * dt
            out[:, 1] += self.mean_speed * np.sin(states[:, 2]) * dt
            return out

        def noise_cov(self, state: FloatArray, control: FloatArray, dt: float) -> FloatArray:
            return np.eye(3) * 1e-6

    ukf = UKF(motion=KeepYaw(mean_speed=1.0), measurement=SeedPylonMeasurement())
    ukf.reset(
        Prior(kind="known", pose=np.array([0.0, 0.0, np.pi - 0.01]), pose_std=(0.1, 0.1, 0.3)),
        make_rng(0),
    )
    ukf.predict(1.0, np.zeros(3))
    assert abs(abs(ukf.x[2]) - np.pi) < 0.02
    assert ukf.P[2, 2] == pytest.approx(0.09, rel=1e-3)
    # E[cos(yaw)] for yaw ~ N(pi, 0.3^2) is -exp(-0.045): the unscented mean is close to it.
    assert ukf.x[0] == pytest.approx(-np.exp(-0.045), abs=0.01)


def test_ukf_rejects_bad_parameters() -> None:
    motion, meas = SeedMotion(mean_speed=0.3), SeedPylonMeasurement()
    with pytest.raises(EstimationError, match="alpha"):
        UKF(motion=motion, measurement=meas, alpha=0.0)
    with pytest.raises(EstimationError, match="kappa"):
        UKF(motion=motion, measurement=meas, kappa=-3.0)


def kf_cfg(name: str, **est: Any) -> dict[str, Any]:
    return {
        "estimator": {"name": name, **est},
        "motion": {"name": "seed", "sigma_yaw": 0.024, "mean_speed": None},
        "measurement": {"name": "seed", "sigma": 0.1, "landmark": None},
        "particles": 1000,
        "resample_threshold": None,
        "resampler": {"name": "multinomial"},
        "extractor": {"name": "max_weight"},
    }


def run(est: Estimator, ep: Episode, start: str = "unknown", seed: int = 0) -> FilterResult:
    return run_filter(
        est,
        t=ep.t,
        dt=ep.dt,
        controls=ep.controls,
        measurements=ep.measurements,
        prior=wiring.build_prior({"kind": start}, ep),
        rng=make_rng(seed),
    )


def test_wiring_builds_kalman_filters_and_rejects_unknown_keys(short_episode: Episode) -> None:
    assert isinstance(wiring.build_estimator(kf_cfg("ekf"), short_episode), EKF)
    ukf = wiring.build_estimator(kf_cfg("ukf", alpha=0.5, beta=2.0, kappa=1.0), short_episode)
    assert isinstance(ukf, UKF) and ukf.alpha == 0.5 and ukf.kappa == 1.0
    with pytest.raises(wiring.ConfigError, match="unknown key"):
        wiring.build_estimator(kf_cfg("ekf", alpha=1.0), short_episode)
    with pytest.raises(wiring.ConfigError, match="unknown key"):
        wiring.build_estimator(kf_cfg("ukf", gamma=1.0), short_episode)
    with pytest.raises(wiring.ConfigError, match="alpha"):
        wiring.build_estimator(kf_cfg("ukf", alpha=2.0), short_episode)


def test_seed_models_kalman_filters_at_least_as_good_as_the_seed_pf(full_episode: Episode) -> None:
    """The issue: the EKF must be at least as good as the seed PF on the same simulated data."""
    ep = full_episode
    assert ep.truth is not None
    pf_cfg = kf_cfg("pf")
    pf = [run(wiring.build_estimator(pf_cfg, ep), ep, seed=s) for s in range(2)]
    pf_rmse = np.mean(
        [metrics.rmse(metrics.path_error(r.means, ep.scenario.expected_path)) for r in pf]
    )
    results = {}
    for name in ("ekf", "ukf"):
        fr = run(wiring.build_estimator(kf_cfg(name), ep), ep)
        assert np.all(np.isfinite(fr.means)) and np.all(np.isfinite(fr.covs))
        assert fr.updated.sum() == sum(len(m) > 0 for m in ep.measurements)
        results[name] = (
            metrics.rmse(metrics.path_error(fr.means, ep.scenario.expected_path)),
            metrics.rmse(metrics.ate(fr.means, ep.truth)),
        )
        assert results[name][0] <= pf_rmse, (results, pf_rmse)
        assert results[name][1] < 0.15, results
    # On these (position-linear) models the UKF and the EKF solve nearly the same problem.
    assert abs(results["ukf"][1] - results["ekf"][1]) < 0.1 * results["ekf"][1], results


def test_kalman_runs_are_deterministic_and_covariances_pd(short_episode: Episode) -> None:
    for name in ("ekf", "ukf"):
        a = run(wiring.build_estimator(kf_cfg(name), short_episode), short_episode)
        b = run(wiring.build_estimator(kf_cfg(name), short_episode), short_episode)
        np.testing.assert_array_equal(a.means, b.means)
        assert np.all(np.linalg.eigvalsh(a.covs) > 0)
        np.testing.assert_allclose(a.covs, np.transpose(a.covs, (0, 2, 1)), atol=1e-15)
        assert np.isnan(a.ess).all()
        assert np.isfinite(a.log_likelihood[a.updated]).all()
        assert np.isnan(a.log_likelihood[~a.updated]).all()


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_runner_writes_kalman_outputs_with_ellipses(name: str, tmp_path: Any) -> None:
    import json

    from eval.results import load_run
    from eval.runner import run as run_config

    cfg = {
        **kf_cfg(name),
        "dataset": {"name": "sim", "seed": 1, "n_steps": 300},
        "start": {"kind": "known", "pose_std": [0.01, 0.01, 0.01]},
        "seed": 0,
        "output": {"plots": True, "snapshot_every": 50, "progress": False},
    }
    run_config(cfg, tmp_path)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["estimator"] == name and m["complete"] is True
    assert m["particles"] is None and m["resampler"] is None and m["mean_ess"] is None
    assert 0 < m["ate_rmse"] < 0.2 and 0 < m["path_rmse"] < 0.2
    assert m["nees_mean"] > 0 and 0 <= m["nees_in_bounds"] <= 1
    assert m["step_time_max_ms"] >= m["step_time_mean_ms"] > 0
    res = load_run(tmp_path)
    ellipses = sorted(k for k in res.arrays if k.startswith("snap_cov_"))
    # Every 50 steps and the last one: steps 0, 50, ..., 250, 299.
    assert [int(k[-6:]) for k in ellipses] == [0, 50, 100, 150, 200, 250, 299]
    assert not any(k.startswith("snap_particles_") for k in res.arrays)
    assert (tmp_path / "trajectory.png").stat().st_size > 10_000


def test_ellipse_scale_is_round_and_only_magnifies_small_ellipses() -> None:
    from eval.plots import ellipse_scale

    tiny = [np.eye(2) * 0.01**2]  # 2-sigma semi-major axis 0.02 m on a 10 m map
    assert ellipse_scale(tiny, 10.0) == 10.0  # 0.2 m >= 1.5% of 10 m
    assert ellipse_scale([np.eye(2)], 10.0) == 1.0
    assert ellipse_scale([], 10.0) == 1.0


def test_nees_bounds_are_the_chi2_quantiles() -> None:
    # Tabulated two-sided 95 % bounds of chi-square(2): -2 ln(0.975) and -2 ln(0.025).
    lo, hi = metrics.chi2_bounds(2)
    assert float(lo) == pytest.approx(-2 * np.log(0.975), rel=1e-9)
    assert float(hi) == pytest.approx(-2 * np.log(0.025), rel=1e-9)
    # Inside means within both bounds, inclusive; non-finite values are left out.
    v = np.array([0.0, float(lo), 1.0, float(hi), 8.0, np.nan])
    assert metrics.fraction_in_chi2_bounds(v, 2) == pytest.approx(3 / 5)


@pytest.mark.parametrize("cls", KALMAN)
def test_filter_on_its_own_model_is_consistent(cls: type) -> None:
    """Data drawn from the filter's own models: position NEES ~ chi2(2) (mean 2, ~95% inside).

    2000 steps of the speed-state model driving around the pylon, lidar-frame measurements
    with the model's noise. The bounds allow for the EKF's linearisation and the correlation of
    successive NEES values (they are not independent draws).
    """
    from models.measurement import LidarFrameMeasurement
    from models.motion import SpeedStateMotion

    rng = np.random.default_rng(21)
    motion = SpeedStateMotion(sigma_speed=0.3, sigma_yaw=0.02, sigma_pos=0.02)
    meas = LidarFrameMeasurement(landmark=(5.0, -5.0), sigma=0.05, state_space=motion.state_space)
    n, dt = 2000, 0.1
    compass = np.cumsum(np.full(n, 0.01))  # a slow left turn, ~3 laps of a circle
    truth = np.zeros((n, 4))
    state = np.array([[0.0, 0.0, 0.0, 1.0]])
    rows = []
    for k in range(n):
        state = motion.sample(state, np.array([compass[k], 0, 0]), dt, rng)
        truth[k] = state[0]
        rows.append(meas.predict(state, np.zeros(2)) + 0.05 * rng.standard_normal((1, 2)))
    kf = cls(motion=motion, measurement=meas)
    fr = run_filter(
        kf,
        t=np.arange(n) * dt,
        dt=np.full(n, dt),
        controls=[np.array([c, 0.0, 0.0]) for c in compass],
        measurements=rows,
        prior=Prior(kind="known", pose=truth[0, :3], pose_std=(0.05, 0.05, 0.02)),
        rng=make_rng(0),
    )
    nees = metrics.position_nees(fr.means, fr.covs, truth)[100:]
    inside = metrics.fraction_in_chi2_bounds(nees, 2)
    assert 1.6 < np.mean(nees) < 2.5, np.mean(nees)
    assert 0.9 < inside < 0.99, inside


def test_runner_projects_beliefs_on_the_pose(tmp_path: Any) -> None:
    from eval.results import load_run
    from eval.runner import run as run_config

    cfg = {
        **kf_cfg("ekf"),
        "motion": {"name": "imu_accel", "accel_var": [1.8373, 1.1991], "yaw_var": 5.8709e-4},
        "dataset": {"name": "sim", "seed": 1, "n_steps": 250},
        "start": {"kind": "known", "pose_std": [1.0, 1.0, 1.0]},
        "seed": 0,
        "output": {"plots": False, "snapshot_every": 50, "progress": False},
    }
    res = run_config(cfg, tmp_path)
    a = load_run(tmp_path).arrays
    assert a["means"].shape == (250, 7)
    np.testing.assert_array_equal(a["pose_indices"], [1, 3, 5])
    np.testing.assert_allclose(a["pose"], a["means"][:, [1, 3, 5]])
    assert a["snap_mean_000050"].shape == (3,) and a["snap_cov_000050"].shape == (3, 3)
    np.testing.assert_allclose(a["snap_cov_000050"][:2, :2], a["covs"][50][np.ix_([1, 3], [1, 3])])
    assert res.metrics["nees_mean"] is not None
