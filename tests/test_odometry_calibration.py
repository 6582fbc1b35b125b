"""Odometry calibration (datasets/calibration.py), the MRCLAM reader's odometry delay and the
unicycle's scale factors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from datasets.calibration import calibrate_odometry
from datasets.mrclam import MrclamOptions, load_mrclam, odometry_segments, read_motion_streams
from datasets.types import DatasetError
from models.errors import ModelError
from models.odometry import UnicycleOdometry
from tests.conftest import shared_data

MRCLAM = "MRCLAM_Dataset6"


def _held_integral(odom: np.ndarray, a: float, b: float) -> np.ndarray:
    """Reference: ``v dt`` of each piece of the zero-order-held forward speed over ``[a, b]``."""
    inner = odom[(odom[:, 0] > a) & (odom[:, 0] < b), 0]
    bp = np.concatenate([[a], inner, [b]])
    idx = np.clip(np.searchsorted(odom[:, 0], bp[:-1], side="right") - 1, 0, None)
    return np.asarray(odom[idx, 1] * np.diff(bp))


def synthetic_log(delay: float, scale: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Commands held for 0.5-2 s (logged at 50 Hz) and the truth of a robot that executes each
    command ``delay`` s late and covers ``scale`` of the commanded distance (exact arcs on a
    1 ms grid)."""
    rng = np.random.default_rng(seed)
    t_cmd, t = [0.0], 0.0
    while t < 120.0:
        t += rng.uniform(0.5, 2.0)
        t_cmd.append(t)
    v = rng.choice([0.0, 0.05, 0.1], size=len(t_cmd))
    w = rng.uniform(-0.5, 0.5, size=len(t_cmd))
    odom_t = np.arange(0.0, 120.0, 0.02)
    idx = np.searchsorted(t_cmd, odom_t, side="right") - 1
    odom = np.column_stack([odom_t, v[idx], w[idx]])
    fine = np.arange(0.0, 120.0, 0.001)
    k = np.clip(np.searchsorted(t_cmd, fine - delay, side="right") - 1, 0, None)
    vel, rate = scale * v[k], w[k]
    yaw = np.concatenate([[0.0], np.cumsum(rate[:-1] * 0.001)])
    x = np.concatenate([[0.0], np.cumsum(vel[:-1] * np.cos(yaw[:-1]) * 0.001)])
    y = np.concatenate([[0.0], np.cumsum(vel[:-1] * np.sin(yaw[:-1]) * 0.001)])
    wrapped = (yaw + np.pi) % (2 * np.pi) - np.pi
    return odom, np.column_stack([fine, x, y, wrapped])[::10]


@settings(max_examples=8, deadline=None)
@given(delay=st.sampled_from([-0.1, 0.0, 0.18, 0.3, 0.5]), scale=st.floats(0.8, 1.1))
def test_recovers_a_known_delay_and_scale(delay: float, scale: float) -> None:
    """Within one grid step (0.02 s) of the delay and 1% of the scale."""
    odom, truth = synthetic_log(delay, scale)
    cal = calibrate_odometry(odom, truth)
    assert abs(cal.delay - delay) <= 0.02 + 1e-9
    assert cal.scale_v == pytest.approx(scale, rel=0.01)
    assert cal.turn_correlation > 0.9


def test_commanded_distance_hand_value() -> None:
    """Commands 1 m/s from t=0, 2 m/s from t=1: over [0.5, 1.5] that is 0.5 + 1.0 m, both
    from the segments the calibration sums and from the test's reference."""
    odom = np.array([[0.0, 1.0, 0.0], [1.0, 2.0, 0.0], [3.0, 0.0, 0.0]])
    seg = odometry_segments(odom[:, 0], odom[:, 1:3], np.array([0.5, 1.5]))[1]
    assert np.sum(seg[:, 0] * seg[:, 1]) == pytest.approx(1.5)
    assert np.sum(_held_integral(odom, 0.5, 1.5)) == pytest.approx(1.5)


def test_rejects_logs_it_cannot_calibrate() -> None:
    odom, truth = synthetic_log(0.2, 1.0)
    with pytest.raises(DatasetError, match="overlap too little"):
        calibrate_odometry(odom[:100], truth[:100])
    still = odom.copy()
    still[:, 2] = 0.0
    with pytest.raises(DatasetError, match="never turns"):
        calibrate_odometry(still, truth)
    with pytest.raises(DatasetError, match=r"\(M, 3\)"):
        calibrate_odometry(odom[:, :2], truth)


def test_mrclam_robots_follow_their_commands_by_about_0_2_s() -> None:
    """The platform's figures the mrclam preset ships: every robot's delay 0.16-0.24 s and
    distance scale 0.88-0.97 (measured 0.18-0.22 s and 0.904-0.956)."""
    for robot in (1, 2, 3, 4, 5):
        cal = calibrate_odometry(*read_motion_streams(shared_data(MRCLAM), robot))
        assert 0.16 <= cal.delay <= 0.24, (robot, cal)
        assert 0.88 <= cal.scale_v <= 0.97, (robot, cal)


def test_odometry_delay_shifts_the_segments() -> None:
    """With a delay d, step k's segments hold the commands logged over (t_{k-1} - d, t_k - d]."""
    root = shared_data(MRCLAM)
    ep = load_mrclam(root, robot=1, options=MrclamOptions(duration=30.0, odometry_delay=0.5))
    odom, _ = read_motion_streams(root, 1)
    t = ep.t + ep.extras["t0_unix"]
    for k in range(1, len(t)):
        seg = ep.controls[k]
        assert np.sum(seg[:, 0]) == pytest.approx(t[k] - t[k - 1], abs=1e-9)
        want = np.sum(_held_integral(odom, t[k - 1] - 0.5, t[k] - 0.5))
        assert np.sum(seg[:, 0] * seg[:, 1]) == pytest.approx(want, abs=1e-9)


@pytest.mark.parametrize("value", ["0.2", True, 7.0])
def test_odometry_delay_must_be_seconds(value: object) -> None:
    with pytest.raises(DatasetError, match=r"dataset\.odometry_delay"):
        MrclamOptions(odometry_delay=value)  # type: ignore[arg-type]


def test_unicycle_scales_are_the_scaled_commands() -> None:
    """scale_v, scale_w: the same relative motion and covariance as the scaled segments."""
    seg = np.array([[0.3, 0.08, 0.4], [0.2, 0.05, -0.2], [0.5, 0.0, 0.1]])
    scaled = seg * np.array([1.0, 0.9, 0.8])
    a = UnicycleOdometry(scale_v=0.9, scale_w=0.8).relative_motion(seg)
    b = UnicycleOdometry().relative_motion(scaled)
    np.testing.assert_allclose(a[0], b[0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(a[1], b[1], rtol=1e-12, atol=1e-18)
    with pytest.raises(ModelError, match=r"motion.scale_v must be in \(0, 10\]"):
        UnicycleOdometry(scale_v=0.0)
