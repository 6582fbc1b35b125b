"""Measurement models that invert their measurement: the drawn states reproduce the reading
(exactly without noise, with the reading's noise otherwise) given each state's heading."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from models.base import POSE_SPACE, InvertibleMeasurement
from models.measurement import LidarFrameMeasurement, SeedPylonMeasurement
from models.motion import SPEED_STATE_SPACE
from models.range_bearing import RangeBearingMeasurement
from models.robust import RobustMeasurement

finite = st.floats(-8.0, 8.0, allow_nan=False)
yaws = st.floats(-3.1, 3.1, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(lx=finite, ly=finite, yaw=yaws, seed=st.integers(0, 2**31))
def test_pylon_inversion_reproduces_the_reading_without_noise(
    lx: float, ly: float, yaw: float, seed: int
) -> None:
    row = np.array([lx, ly])
    for model in (
        SeedPylonMeasurement(landmark=(5.0, -5.0), sigma=1e-12),
        LidarFrameMeasurement(landmark=(5.0, -5.0), sigma=1e-12),
    ):
        states = np.array([[0.0, 0.0, yaw], [3.0, 1.0, yaw]])
        out = model.invert(row[None, :], states, np.random.default_rng(seed))
        assert np.allclose(out[:, 2], yaw)  # the heading is the state's own
        pred = model.predict(out, row)
        obs = model.observed(row, out)
        np.testing.assert_allclose(obs, pred, atol=1e-9)


def test_pylon_inversion_spreads_with_the_readings_noise() -> None:
    rng = np.random.default_rng(3)
    n = 20_000
    model = LidarFrameMeasurement(landmark=(5.0, -5.0), sigma=0.02)
    row = np.array([[1.5, 6.0]])
    states = np.zeros((n, 3))
    states[:, 2] = 0.3
    out = model.invert(row, states, rng)
    # Residual in the lidar frame is the added noise: zero mean, sigma per axis (3 % at n=2e4).
    resid = row - model.predict(out, row[0])
    np.testing.assert_allclose(resid.mean(axis=0), 0.0, atol=0.001)
    np.testing.assert_allclose(resid.std(axis=0), 0.02, rtol=0.03)


def test_inversion_keeps_other_state_dimensions() -> None:
    model = LidarFrameMeasurement(landmark=(0.0, 0.0), sigma=0.01, state_space=SPEED_STATE_SPACE)
    states = np.array([[9.0, 9.0, 0.5, 1.25], [9.0, 9.0, -0.5, 0.75]])
    out = model.invert(np.array([[1.0, 2.0]]), states, np.random.default_rng(0))
    np.testing.assert_array_equal(out[:, 2:], states[:, 2:])
    assert not np.allclose(out[:, :2], 9.0)


@settings(max_examples=40, deadline=None)
@given(r=st.floats(0.3, 6.0), b=yaws, yaw=yaws, lm=st.integers(0, 2), seed=st.integers(0, 2**31))
def test_range_bearing_inversion_is_consistent_with_its_row(
    r: float, b: float, yaw: float, lm: int, seed: int
) -> None:
    model = RangeBearingMeasurement(
        landmarks=((1.0, 2.0), (-3.0, 0.5), (4.0, -4.0)), sigma_range=1e-12, sigma_bearing=1e-12
    )
    row = np.array([float(lm), r, b])
    states = np.array([[0.0, 0.0, yaw]])
    out = model.invert(row[None, :], states, np.random.default_rng(seed))
    assert out[0, 2] == yaw
    pred = model.predict(out, row)[0]
    assert abs(pred[0] - r) < 1e-9
    assert abs(model.residual(np.array([0.0, b]), np.array([0.0, pred[1]]))[1]) < 1e-9


def test_range_bearing_inversion_with_uniform_headings_rings_the_landmark() -> None:
    model = RangeBearingMeasurement(landmarks=((2.0, 1.0),), sigma_range=0.05)
    rng = np.random.default_rng(1)
    states = np.zeros((5000, 3))
    states[:, 2] = rng.uniform(-np.pi, np.pi, 5000)
    out = model.invert(np.array([[0.0, 3.0, 0.4]]), states, rng)
    dist = np.hypot(out[:, 0] - 2.0, out[:, 1] - 1.0)
    assert abs(dist.mean() - 3.0) < 0.005 and abs(dist.std() - 0.05) < 0.005
    angle = np.arctan2(out[:, 1] - 1.0, out[:, 0] - 2.0)
    # The positions go all around the landmark: each quadrant holds about a quarter of them.
    counts = np.histogram(angle, bins=4, range=(-np.pi, np.pi))[0]
    assert counts.min() > 0.2 * 5000


def test_range_bearing_inversion_chooses_among_the_rows() -> None:
    model = RangeBearingMeasurement(
        landmarks=((0.0, 0.0), (10.0, 0.0)), sigma_range=1e-9, sigma_bearing=1e-9
    )
    states = np.zeros((2000, 3))
    rows = np.array([[0.0, 1.0, 0.0], [1.0, 2.0, 0.0]])
    out = model.invert(rows, states, np.random.default_rng(4))
    # Heading 0, bearing 0: one metre west of landmark 0 or two metres west of landmark 1.
    xs = np.round(out[:, 0], 6)
    assert set(np.unique(xs)) == {-1.0, 8.0}
    assert 0.4 < np.mean(xs == -1.0) < 0.6


def test_robust_wrapper_and_protocol_offer_the_base_inversion() -> None:
    base = SeedPylonMeasurement(landmark=(5.0, -5.0), sigma=0.1)
    robust = RobustMeasurement(base=base)
    assert isinstance(base, InvertibleMeasurement)
    assert isinstance(robust, InvertibleMeasurement)
    states = np.zeros((3, 3))
    a = robust.invert(np.array([[1.0, 2.0]]), states, np.random.default_rng(5))
    b = base.invert(np.array([[1.0, 2.0]]), states, np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    assert POSE_SPACE.dim == 3


def test_inversion_of_no_rows_returns_the_states() -> None:
    model = SeedPylonMeasurement()
    states = np.ones((4, 3))
    out = model.invert(np.zeros((0, 2)), states, np.random.default_rng(0))
    np.testing.assert_array_equal(out, states)
