"""Truth-free and time-based scores (predictive log-likelihood, NIS, time above a bound,
convergence time): hand values."""

from __future__ import annotations

import numpy as np
import pytest

from estimators.base import Prior
from estimators.particle_filter import ParticleFilter
from eval import metrics
from models.odometry import UnicycleOdometry
from models.range_bearing import RangeBearingMeasurement


def test_time_fraction_weights_steps_by_duration() -> None:
    t = np.array([0.0, 1.0, 1.5, 4.0])
    above = np.array([True, False, True, False])
    valid = np.ones(4, dtype=bool)
    # Durations 1, 0.5, 2.5 and the median 1 for the last: (1 + 2.5) / 5.
    assert metrics.time_fraction(above, t, valid) == pytest.approx(3.5 / 5.0)
    valid[2] = False
    assert metrics.time_fraction(above, t, valid) == pytest.approx(1.0 / 2.5)
    assert np.isnan(metrics.time_fraction(above, t, np.zeros(4, dtype=bool)))


def test_convergence_time_needs_the_error_to_stay_low() -> None:
    t = np.arange(0.0, 40.0, 1.0) + 100.0
    e = np.full(40, 0.2)
    e[:5] = 2.0
    e[12] = 0.8  # a relapse: converged only from step 13 (13 s after the start)
    assert metrics.convergence_time(e, t, threshold=0.5, hold=10.0) == pytest.approx(13.0)
    e[30] = 0.9  # too short a stretch after 13 s: then from 31, which lasts only 8 s
    assert metrics.convergence_time(e, t, threshold=0.5, hold=10.0) == pytest.approx(13.0)
    e[20] = 0.9
    assert np.isnan(metrics.convergence_time(e, t, threshold=0.5, hold=10.0))


def test_pf_log_likelihood_is_the_predictive_density(rng: np.random.Generator) -> None:
    """log sum_i w_i p(z | x_i): with no motion noise and one pose, exactly log p(z | x)."""
    quiet = UnicycleOdometry(sigma_v=0.0, sigma_w=0.0, alpha_v=0.0, alpha_w=0.0, alpha_vw=0.0)
    meas = RangeBearingMeasurement(landmarks=((3.0, 4.0),), outlier_prob=0.0)
    pf = ParticleFilter(motion=quiet, measurement=meas, num_particles=50)
    pf.reset(Prior(kind="known", pose=np.zeros(3)), rng)
    rows = np.array([[0.0, 5.1, 0.95]])
    out = pf.step(0.0, np.empty((0, 3)), rows)
    assert out.log_likelihood == pytest.approx(meas.log_likelihood(rows, np.zeros((1, 3)))[0])
    # With spread particles it is the log of the *mean* likelihood, not the mean log.
    pf.reset(Prior(kind="unknown", pose=np.zeros(3), box=(-1, 1, -1, 1)), rng)
    before = pf.particles.copy()
    out = pf.step(0.0, np.empty((0, 3)), rows)
    ll = meas.log_likelihood(rows, before)
    assert out.log_likelihood == pytest.approx(np.log(np.mean(np.exp(ll))))


def test_ekf_reports_the_nis_of_its_update_and_gates_outliers() -> None:
    from estimators.ekf import EKF

    quiet = UnicycleOdometry(sigma_v=0.0, sigma_w=0.0, alpha_v=0.0, alpha_w=0.0, alpha_vw=0.0)
    meas = RangeBearingMeasurement(landmarks=((3.0, 4.0),))
    ekf = EKF(motion=quiet, measurement=meas)  # type: ignore[arg-type]
    std = (0.1, 0.1, 0.03)
    ekf.reset(Prior(kind="known", pose=np.zeros(3), pose_std=std), np.random.default_rng(0))
    row = np.array([0.0, 5.1, np.arctan2(4, 3) + 0.02])
    p = np.diag(np.square(std))
    h = meas.jacobian(np.zeros(3), row)
    s = h @ p @ h.T + meas.noise_cov(row)
    y = np.array([0.1, 0.02])
    out = ekf.step(0.0, np.empty((0, 3)), row[None])
    assert out.nis == pytest.approx(float(y @ np.linalg.solve(s, y)), rel=1e-9)
    assert out.nis_dof == 2 and out.updated
    # A 3 m range error is far outside the 99.9 % gate: no update, no NIS.
    ekf.reset(Prior(kind="known", pose=np.zeros(3), pose_std=std), np.random.default_rng(0))
    out = ekf.step(0.0, np.empty((0, 3)), np.array([[0.0, 2.0, 0.9]]))
    assert not out.updated and np.isnan(out.nis) and np.isnan(out.log_likelihood)
    np.testing.assert_allclose(out.mean, np.zeros(3))
