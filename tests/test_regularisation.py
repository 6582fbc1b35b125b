"""Gaussian-kernel regularisation: the optimal bandwidth, the kernel's covariance, and a PF that
no longer collapses onto copies of one particle under a sharp likelihood."""

from __future__ import annotations

import numpy as np
import pytest

from estimators.base import Prior
from estimators.particle_filter import ParticleFilter
from estimators.regularisation import Regularisation, optimal_bandwidth, sqrt_psd
from models.base import POSE_SPACE
from models.errors import EstimationError
from models.measurement import LidarFrameMeasurement
from models.motion import SPEED_STATE_SPACE, SpeedStateMotion


def test_optimal_bandwidth_matches_the_hand_computed_rule() -> None:
    # (4 / (N (d + 2)))^(1 / (d + 4)): N = 1000, d = 4 -> (4 / 6000)^(1/8).
    assert optimal_bandwidth(1000, 4) == pytest.approx((4 / 6000) ** 0.125, rel=1e-12)
    assert optimal_bandwidth(1000, 4) == pytest.approx(0.400856, abs=1e-6)
    # d = 1, N = 100: (4 / 300)^(1/5) = 0.421685
    assert optimal_bandwidth(100, 1) == pytest.approx(0.421685, abs=1e-6)
    assert optimal_bandwidth(10_000, 2) < optimal_bandwidth(100, 2)
    with pytest.raises(EstimationError):
        optimal_bandwidth(0, 2)


def test_square_root_of_singular_and_full_covariances() -> None:
    s = np.array([[4.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 0.0]])
    d = sqrt_psd(s)
    np.testing.assert_allclose(d @ d.T, s, atol=1e-12)
    np.testing.assert_allclose(sqrt_psd(np.zeros((2, 2))), 0.0)
    # A covariance a hair below PSD (round-off) does not produce NaN.
    assert np.all(np.isfinite(sqrt_psd(np.array([[1.0, 1.0], [1.0, 1.0 - 1e-16]]))))


def _cloud(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    cov = np.array([[0.04, 0.01, 0.0], [0.01, 0.02, 0.0], [0.0, 0.0, 0.01]])
    return rng.multivariate_normal([1.0, -2.0, 0.5], cov, size=n), cov


def test_jitter_grows_the_covariance_by_one_plus_h_squared() -> None:
    rng = np.random.default_rng(0)
    n = 40_000
    x, cov = _cloud(n, rng)
    reg = Regularisation(scale=1.0)
    out = reg.jitter(x, cov, POSE_SPACE, rng)
    h = reg.bandwidth(n, 3)
    emp = np.cov(out.T)
    np.testing.assert_allclose(emp, (1 + h * h) * np.cov(x.T), atol=0.002)
    np.testing.assert_allclose(reg.inflate(cov, n, POSE_SPACE), (1 + h * h) * cov)
    # The mean is unchanged (statistically: 4 standard errors).
    assert np.all(np.abs(out.mean(0) - x.mean(0)) < 4 * np.sqrt(np.diag(cov) * h * h / n))


def test_shrinkage_keeps_the_covariance() -> None:
    rng = np.random.default_rng(1)
    n = 40_000
    x, cov = _cloud(n, rng)
    reg = Regularisation(scale=2.0, shrink=True)
    out = reg.jitter(x, np.cov(x.T), POSE_SPACE, rng)
    np.testing.assert_allclose(np.cov(out.T), np.cov(x.T), atol=0.0015)
    np.testing.assert_allclose(reg.inflate(cov, n, POSE_SPACE), cov)


def test_jitter_only_moves_the_chosen_dimensions_and_wraps_angles() -> None:
    rng = np.random.default_rng(2)
    x = np.column_stack([np.zeros(500), np.zeros(500), np.full(500, np.pi - 1e-3), np.ones(500)])
    cov = np.diag([1.0, 1.0, 1.0, 1.0])
    out = Regularisation(dims=(2,)).jitter(x, cov, SPEED_STATE_SPACE, rng)
    np.testing.assert_array_equal(out[:, [0, 1, 3]], x[:, [0, 1, 3]])
    assert np.all((out[:, 2] >= -np.pi) & (out[:, 2] < np.pi))
    assert np.any(out[:, 2] < 0)  # some crossed pi and were wrapped


def test_invalid_settings_are_rejected() -> None:
    with pytest.raises(EstimationError, match="scale"):
        Regularisation(scale=0.0)
    with pytest.raises(EstimationError, match="dims"):
        Regularisation(dims=(0, 0))
    with pytest.raises(EstimationError, match="outside"):
        Regularisation(dims=(7,)).jitter(
            np.zeros((3, 3)), np.eye(3), POSE_SPACE, np.random.default_rng(0)
        )


def _sharp_filter(regularise: bool) -> ParticleFilter:
    motion = SpeedStateMotion(sigma_speed=0.0, sigma_yaw=0.0, sigma_pos=0.0)
    meas = LidarFrameMeasurement(landmark=(0.0, 5.0), sigma=0.01, state_space=motion.state_space)
    return ParticleFilter(
        motion=motion,
        measurement=meas,
        num_particles=500,
        compiled=False,
        regularisation=Regularisation() if regularise else None,
    )


@pytest.mark.parametrize("regularise", [False, True])
def test_sharp_likelihood_collapses_the_cloud_only_without_regularisation(regularise: bool) -> None:
    """No process noise, a 1 cm lidar, a 1 m prior: without roughening the resampled cloud is a
    handful of distinct particles forever; with it the cloud stays diverse and its mean is
    within 3 cm of the truth. Without any process noise its spread still shrinks faster than
    the posterior's (measured 0.3 mm in x after 30 readings, the posterior's is about 1.8 mm):
    the kernel slows the collapse, it does not replace process noise."""
    pf = _sharp_filter(regularise)
    rng = np.random.default_rng(7)
    pf.reset(Prior(kind="unknown", pose=np.zeros(3), box=(-1.0, 1.0, -1.0, 1.0)), rng)
    truth = np.array([[0.2, -0.1, 0.0, 0.0]])
    meas = pf.measurement
    for _ in range(30):
        z = meas.predict(truth, None)[0] + 0.01 * rng.standard_normal(2)
        out = pf.step(0.1, np.zeros(3), z[None, :])
    distinct = len(np.unique(pf.particles[:, 0]))
    if regularise:
        assert distinct == pf.num_particles
        assert np.hypot(*(out.mean[:2] - truth[0, :2])) < 0.03
        assert 0.0 < np.sqrt(out.cov[0, 0]) < 0.05
    else:
        assert distinct < 20
