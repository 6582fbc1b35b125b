"""models.angles: the one implementation of wrapping, wrapped residuals and circular means."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models import angles
from models.base import POSE_SPACE
from models.frames import wrap_angle

finite_angles = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False)


def test_wrap_hand_values() -> None:
    got = angles.wrap(np.array([0.0, np.pi, -np.pi, 3 * np.pi / 2, -3 * np.pi / 2, 7.0]))
    np.testing.assert_allclose(got, [0.0, -np.pi, -np.pi, -np.pi / 2, np.pi / 2, 7.0 - 2 * np.pi])
    assert wrap_angle is angles.wrap


@settings(max_examples=300, deadline=None)
@given(finite_angles)
def test_wrap_fast_matches_wrap_within_an_ulp_and_stays_in_range(a: float) -> None:
    exact = float(angles.wrap(a))
    fast = float(angles.wrap_fast(a))
    assert -np.pi <= exact < np.pi
    assert -np.pi - 1e-12 <= fast <= np.pi
    # Same angle on the circle (a value just below pi may come out as -pi in the other).
    assert abs(np.angle(np.exp(1j * (exact - fast)))) <= 4 * np.spacing(max(abs(a), np.pi))


def test_wrapped_residual_wraps_only_the_listed_components() -> None:
    a = np.array([[1.0, 2.0, 3.0]])
    b = np.array([[0.0, -4.0, -3.0]])
    r = angles.wrapped_residual(a, b, (2,))
    np.testing.assert_allclose(r, [[1.0, 6.0, 6.0 - 2 * np.pi]])
    np.testing.assert_allclose(angles.wrapped_residual(a, b, ()), a - b)
    # The state space's residual is this function.
    np.testing.assert_allclose(POSE_SPACE.residual(a, b), r)


def test_circular_weighted_mean_across_the_branch_cut() -> None:
    pts = np.array([[0.0, 0.0, np.pi - 0.1], [2.0, 4.0, -np.pi + 0.1]])
    w = np.array([0.5, 0.5])
    m = angles.circular_weighted_mean(pts, w, (2,))
    np.testing.assert_allclose(m[:2], [1.0, 2.0])
    assert abs(abs(m[2]) - np.pi) < 1e-12  # not 0, as the linear mean would give
    # Unequal weights: atan2 of the weighted sines and cosines (hand-computed).
    w2 = np.array([0.75, 0.25])
    pts2 = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.pi / 2]])
    m2 = angles.circular_weighted_mean(pts2, w2, (2,))
    assert m2[2] == pytest.approx(np.arctan2(0.25, 0.75))
    np.testing.assert_allclose(POSE_SPACE.weighted_mean(pts2, w2), m2)
