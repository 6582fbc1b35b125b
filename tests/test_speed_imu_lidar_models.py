"""The speed-state, Lab 3 (IMU) and lidar-frame models: hand values, Jacobians, noise."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from models.base import GaussianMeasurementModel
from models.errors import ModelError
from models.measurement import LidarFrameMeasurement, SeedPylonMeasurement
from models.motion import (
    IMU_STATE_SPACE,
    SPEED_STATE_SPACE,
    ImuAccelMotion,
    SpeedStateMotion,
)


def numeric_jacobian(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray) -> np.ndarray:
    eps = 1e-6
    cols = []
    for j in range(x.size):
        d = np.zeros_like(x)
        d[j] = eps
        cols.append((f(x + d) - f(x - d)) / (2 * eps))
    return np.stack(cols, axis=1)


# -- speed_state ----------------------------------------------------------------------------


def test_speed_state_mean_hand_computed() -> None:
    m = SpeedStateMotion()
    # v = 2 m/s, compass says north: moves 0.2 m north in 0.1 s; yaw := compass; v kept.
    out = m.mean(np.array([[1.0, 1.0, 0.3, 2.0]]), np.array([np.pi / 2, 9.0, 9.0]), 0.1)
    np.testing.assert_allclose(out, [[1.0, 1.2, np.pi / 2, 2.0]], atol=1e-12)


@pytest.mark.parametrize("compass", [0.3, -2.9, 3.1])
def test_speed_state_jacobian_matches_finite_differences(compass: float) -> None:
    m = SpeedStateMotion()
    u = np.array([compass, 0.0, 0.0])
    x = np.array([2.0, -3.0, 0.5, 0.7])
    num = numeric_jacobian(lambda s: m.mean(s[None], u, 0.1)[0], x)
    np.testing.assert_allclose(m.jacobian(x, u, 0.1), num, atol=1e-8)


def test_speed_state_noise_cov_matches_sample_cov(rng: np.random.Generator) -> None:
    m = SpeedStateMotion(sigma_speed=0.5, sigma_yaw=0.03, sigma_pos=0.05)
    x = np.array([0.0, 0.0, 0.0, 0.4])
    u = np.array([0.2, 0.0, 0.0])
    s = m.sample(np.tile(x, (200_000, 1)), u, 0.1, rng)
    np.testing.assert_allclose(np.cov(s.T), m.noise_cov(x, u, 0.1), atol=3e-5)
    np.testing.assert_allclose(s.mean(axis=0), m.mean(x[None], u, 0.1)[0], atol=2e-3)


def test_speed_state_rejects_negative_noise() -> None:
    with pytest.raises(ModelError, match="sigma_speed"):
        SpeedStateMotion(sigma_speed=-1.0)


# -- imu_accel (Lab 3) ------------------------------------------------------------------------


def test_imu_accel_mean_hand_computed() -> None:
    m = ImuAccelMotion()
    #        x_dot  x    y_dot  y    th_dot th   th_prev
    x = np.array([[1.0, 2.0, -0.5, 3.0, 0.0, 0.4, 0.2]])
    # Compass yaw pi/2 (north); body accel (1, 0) forward -> global (0, 1); (0, 2) left -> (-2, 0).
    u = np.array([np.pi / 2, 1.0, 2.0])  # seed control [compass_yaw, accel_x, accel_y]
    out = m.mean(x, u, 0.1)[0]
    expected = [
        1.0 + (1.0 * 0.0 - 2.0 * 1.0) * 0.1,  # x_dot + (ax c - ay s) dt = 0.8
        2.0 + 1.0 * 0.1,  # x + x_dot dt (the old velocity)
        -0.5 + (1.0 * 1.0 + 2.0 * 0.0) * 0.1,  # y_dot + (ax s + ay c) dt = -0.4
        3.0 - 0.5 * 0.1,
        (0.4 - 0.2) / 0.1,  # theta_dot = (theta - theta_prev) / dt
        np.pi / 2,  # theta := compass
        0.4,  # theta_prev := theta
    ]
    np.testing.assert_allclose(out, expected, atol=1e-12)
    assert IMU_STATE_SPACE.pose_indices == (1, 3, 5)
    np.testing.assert_allclose(IMU_STATE_SPACE.pose(out[None])[0], [2.1, 2.95, np.pi / 2])


def test_imu_accel_first_step_and_fixed_dt() -> None:
    x = np.array([[0.0, 0.0, 0.0, 0.0, 0.7, 0.4, 0.2]])
    u = np.array([0.1, 1.0, 0.0])
    out = ImuAccelMotion().mean(x, u, 0.0)[0]
    # dt = 0 (a log's first step): nothing moves, theta_dot is kept (no division by zero).
    np.testing.assert_allclose(out, [0.0, 0.0, 0.0, 0.0, 0.7, 0.1, 0.4], atol=1e-12)
    fixed = ImuAccelMotion(fixed_dt=0.1)
    np.testing.assert_allclose(fixed.mean(x, u, 0.37), ImuAccelMotion().mean(x, u, 0.1))


@pytest.mark.parametrize("dt", [0.1, 0.25])
def test_imu_accel_jacobians_match_finite_differences(dt: float) -> None:
    m = ImuAccelMotion()
    x = np.array([0.3, 1.0, -0.2, -4.0, 0.1, 0.8, 0.75])
    u = np.array([0.9, 0.4, -0.3])
    num_x = numeric_jacobian(lambda s: m.mean(s[None], u, dt)[0], x)
    np.testing.assert_allclose(m.jacobian(x, u, dt), num_x, atol=1e-7)

    def f_of_lab_u(lab_u: np.ndarray) -> np.ndarray:  # lab_u = [a_x, a_y, yaw]
        return m.mean(x[None], np.array([lab_u[2], lab_u[0], lab_u[1]]), dt)[0]

    num_u = numeric_jacobian(f_of_lab_u, m.lab_control(u))
    np.testing.assert_allclose(m.control_jacobian(x, u, dt), num_u, atol=1e-7)


def test_imu_accel_q_is_gu_r_gut_and_matches_samples(rng: np.random.Generator) -> None:
    m = ImuAccelMotion()
    x = np.array([0.3, 1.0, -0.2, -4.0, 0.1, 0.8, 0.75])
    u = np.array([0.9, 0.4, -0.3])
    gu = m.control_jacobian(x, u, 0.1)
    r = np.diag([1.8373, 1.1991, 5.8709e-4])
    np.testing.assert_allclose(m.noise_cov(x, u, 0.1), gu @ r @ gu.T, rtol=1e-12)
    s = m.sample(np.tile(x, (200_000, 1)), u, 0.1, rng)
    # Linear in the accelerations, so the sample covariance matches Q closely (yaw is small).
    np.testing.assert_allclose(np.cov(s.T), m.noise_cov(x, u, 0.1), atol=2e-4)


def test_imu_accel_rejects_bad_parameters() -> None:
    with pytest.raises(ModelError, match="accel_var"):
        ImuAccelMotion(accel_var=(1.0, -1.0))
    with pytest.raises(ModelError, match="fixed_dt"):
        ImuAccelMotion(fixed_dt=0.0)


# -- lidar_frame ------------------------------------------------------------------------------


def test_lidar_frame_predict_hand_computed() -> None:
    meas = LidarFrameMeasurement(landmark=(5.0, -5.0), sigma=0.1)
    # At the origin facing east the pylon (5, -5) is 5 m ahead and 5 m to the right: (5, 5).
    # Facing south (yaw -pi/2) it is 5 m ahead and 5 m to the left: (-5, 5).
    states = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -np.pi / 2]])
    np.testing.assert_allclose(meas.predict(states, np.zeros(2)), [[5, 5], [-5, 5]], atol=1e-12)


@pytest.mark.parametrize(
    ("space", "state"),
    [
        (None, np.array([1.0, -2.0, 0.3])),
        (SPEED_STATE_SPACE, np.array([7.0, -9.0, -2.8, 0.4])),
        (IMU_STATE_SPACE, np.array([0.1, 9.5, 0.2, -1.0, 0.0, 1.9, 1.8])),
    ],
)
def test_measurement_jacobians_match_finite_differences(space: object, state: np.ndarray) -> None:
    kw = {} if space is None else {"state_space": space}
    row = np.array([3.0, 4.0])
    for meas in (LidarFrameMeasurement(**kw), SeedPylonMeasurement(**kw)):  # type: ignore[arg-type]
        num = numeric_jacobian(lambda s, m=meas: m.predict(s[None], row)[0], state)
        np.testing.assert_allclose(meas.jacobian(state, row), num, atol=1e-7)


def test_lidar_frame_likelihood_matches_generic_and_reads_pose_indices() -> None:
    rng = np.random.default_rng(4)
    meas = LidarFrameMeasurement(sigma=0.05, state_space=IMU_STATE_SPACE)
    states = rng.normal(size=(40, 7)) * 3
    rows = np.array([[4.0, 5.0], [4.1, 4.9]])
    generic = GaussianMeasurementModel.log_likelihood(meas, rows, states)
    np.testing.assert_allclose(meas.log_likelihood(rows, states), generic, rtol=1e-12)
    # Only x (1), y (3) and theta (5) matter.
    moved = states.copy()
    moved[:, [0, 2, 4, 6]] += 10.0
    np.testing.assert_allclose(meas.log_likelihood(rows, moved), generic, rtol=1e-12)
    best = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    exact = LidarFrameMeasurement(sigma=0.05, state_space=IMU_STATE_SPACE)
    assert exact.log_likelihood(np.array([[5.0, 5.0]]), best)[0] == pytest.approx(
        -np.log(2 * np.pi * 0.05**2)
    )


def test_lidar_frame_rejects_bad_sigma() -> None:
    with pytest.raises(ModelError, match="sigma"):
        LidarFrameMeasurement(sigma=-0.1)
