"""Seed motion and measurement models: hand-computed values, Jacobians, noise, likelihoods."""

from __future__ import annotations

import numpy as np
import pytest

from models import SeedMotion, SeedPylonMeasurement, seed_mean_speed
from models.errors import ModelError
from models.frames import global_to_lidar


def test_eq2_mean_speed() -> None:
    # 40 m over 1010 stamps of 0.1 s.
    assert seed_mean_speed(40.0, 1010, 0.1) == pytest.approx(40.0 / 101.0)


def test_motion_mean_hand_computed() -> None:
    m = SeedMotion(mean_speed=0.5, sigma_yaw=0.0)
    x = np.array([[1.0, 2.0, np.pi / 2]])
    out = m.mean(x, np.array([0.3, 0.0, 0.0]), 0.1)
    # Moves along the *previous* yaw (north), then takes the compass yaw.
    np.testing.assert_allclose(out, [[1.0, 2.05, 0.3]], atol=1e-15)


def test_motion_sample_speed_bounds_and_yaw_noise(rng: np.random.Generator) -> None:
    m = SeedMotion(mean_speed=0.4, sigma_yaw=0.05)
    n = 200_000
    x = np.zeros((n, 3))
    out = m.sample(x, np.array([0.2, 0.0, 0.0]), 0.1, rng)
    step = out[:, 0] / 0.1  # speed, yaw 0 -> all along x
    assert step.min() >= 0.0 and step.max() <= 0.8
    assert np.all(out[:, 1] == 0.0)
    # U(0, 0.8): mean 0.4, var 0.8^2/12; yaw N(0.2, 0.05^2). 5-sigma Monte Carlo bounds.
    assert abs(step.mean() - 0.4) < 5 * np.sqrt(0.8**2 / 12 / n)
    assert abs(out[:, 2].mean() - 0.2) < 5 * 0.05 / np.sqrt(n)
    assert abs(out[:, 2].std() - 0.05) < 0.001


def test_motion_noise_cov_matches_sample_cov(rng: np.random.Generator) -> None:
    m = SeedMotion(mean_speed=0.4, sigma_yaw=0.03)
    state = np.array([0.0, 0.0, 0.7])
    u = np.array([0.75, 0.0, 0.0])
    samples = m.sample(np.tile(state, (200_000, 1)), u, 0.1, rng)
    np.testing.assert_allclose(np.cov(samples.T), m.noise_cov(state, u, 0.1), atol=2e-5)
    np.testing.assert_allclose(samples.mean(axis=0), m.mean(state[None], u, 0.1)[0], atol=1e-3)


def test_motion_jacobian_matches_finite_differences() -> None:
    m = SeedMotion(mean_speed=0.4)
    u = np.array([0.1, 0.0, 0.0])
    for state in (np.array([1.0, -2.0, 0.3]), np.array([5.0, 5.0, -2.5])):
        jac = m.jacobian(state, u, 0.1)
        eps = 1e-6
        num = np.zeros((3, 3))
        for j in range(3):
            d = np.zeros(3)
            d[j] = eps
            num[:, j] = (
                m.mean((state + d)[None], u, 0.1)[0] - m.mean((state - d)[None], u, 0.1)[0]
            ) / (2 * eps)
        np.testing.assert_allclose(jac, num, atol=1e-8)


def test_motion_rejects_bad_parameters() -> None:
    with pytest.raises(ModelError, match="sigma_yaw"):
        SeedMotion(mean_speed=0.4, sigma_yaw=-1.0)
    with pytest.raises(ModelError, match="mean_speed"):
        SeedMotion(mean_speed=float("nan"))


def test_measurement_log_likelihood_hand_computed() -> None:
    meas = SeedPylonMeasurement(landmark=(5.0, -5.0), sigma=0.5)
    # At the origin facing east the pylon is at offset (5, -5): lidar (5, 5).
    states = np.array([[0.0, 0.0, 0.0], [0.3, -0.4, 0.0]])
    ll = meas.log_likelihood(np.array([[5.0, 5.0]]), states)
    norm = -np.log(2 * np.pi * 0.25)
    # Second state: residual (5 - 4.7, -5 + 4.6) = (0.3, -0.4), |r|^2 = 0.25 -> -0.5 * 0.25 / 0.25.
    np.testing.assert_allclose(ll, [norm, norm - 0.5], atol=1e-12)


def test_measurement_matches_generic_gaussian_and_jacobian() -> None:
    from models.base import GaussianMeasurementModel

    meas = SeedPylonMeasurement(sigma=0.2)
    rng = np.random.default_rng(1)
    states = rng.normal(size=(50, 3)) * [3, 3, 1]
    rows = global_to_lidar(np.array([[4.0, -4.5]]), 0.2)
    generic = GaussianMeasurementModel.log_likelihood(meas, rows, states)
    np.testing.assert_allclose(meas.log_likelihood(rows, states), generic, rtol=1e-12)
    np.testing.assert_allclose(meas.jacobian(states[0], rows[0]), [[-1, 0, 0], [0, -1, 0]])


def test_measurement_rejects_bad_sigma() -> None:
    with pytest.raises(ModelError, match="sigma"):
        SeedPylonMeasurement(sigma=0.0)
