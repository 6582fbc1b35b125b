"""Metrics: hand-computed path errors, eq. (5) versus the true distance, eq. (6), ATE, NEES."""

from __future__ import annotations

import numpy as np
import pytest

from eval import metrics

SQUARE = np.array([[0, 0], [10, 0], [10, -10], [0, -10], [0, 0]], dtype=float)


def test_point_to_polyline_hand_values() -> None:
    pts = np.array([[5.0, 0.3], [5.0, -5.0], [11.0, 1.0], [-0.5, -4.0], [12.0, -5.0]])
    np.testing.assert_allclose(
        metrics.point_to_polyline(pts, SQUARE), [0.3, 5.0, np.sqrt(2.0), 0.5, 2.0]
    )


def test_eq5_agrees_inside_the_square_and_beyond_corners() -> None:
    inside = np.array([[3.0, -0.2], [9.9, -4.0], [5.0, -5.0], [0.1, -9.0]])
    np.testing.assert_allclose(
        metrics.report_eq5(inside), metrics.point_to_polyline(inside, SQUARE)
    )
    corner = np.array([[11.0, 1.0], [-1.0, -11.0]])
    np.testing.assert_allclose(
        metrics.report_eq5(corner), metrics.point_to_polyline(corner, SQUARE)
    )


def test_eq5_is_wrong_outside_one_bound() -> None:
    # x = 12 (outside), y = -0.5 (inside the y bounds): the nearest side is x = 10, 2 m away,
    # but eq. (5) takes |y| = 0.5, the distance to the *line* of the top side, which ends at x = 10.
    p = np.array([[12.0, -0.5]])
    assert metrics.report_eq5(p)[0] == pytest.approx(0.5)
    assert metrics.point_to_polyline(p, SQUARE)[0] == pytest.approx(2.0)


def test_running_rmse_eq6() -> None:
    np.testing.assert_allclose(
        metrics.running_rmse(np.array([3.0, 4.0, 0.0])), [3.0, np.sqrt(12.5), np.sqrt(25 / 3)]
    )
    assert metrics.rmse(np.array([3.0, 4.0])) == pytest.approx(np.sqrt(12.5))
    assert np.isnan(metrics.rmse(np.array([np.nan])))


def test_ate_and_heading() -> None:
    est = np.array([[0.0, 0.0, 3.1], [1.0, 1.0, 0.0]])
    truth = np.array([[3.0, 4.0, -3.1], [1.0, 1.0, 0.5]])
    np.testing.assert_allclose(metrics.ate(est, truth), [5.0, 0.0])
    np.testing.assert_allclose(
        metrics.heading_error(est[:, 2], truth[:, 2]), [2 * np.pi - 6.2, 0.5], atol=1e-12
    )


def test_position_nees_hand_value() -> None:
    est = np.array([[1.0, 2.0]])
    truth = np.array([[0.0, 0.0]])
    cov = np.array([[[4.0, 0.0], [0.0, 1.0]]])
    # e = (1, 2): 1/4 + 4/1 = 4.25
    np.testing.assert_allclose(metrics.position_nees(est, cov, truth), [4.25], rtol=1e-9)


def test_position_nees_undefined_for_a_point_mass() -> None:
    # A PF whose particles all sit on one spot has a zero covariance: NaN, not 1e12-scale.
    est = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    truth = np.array([[0.001, 0.0], [0.001, 0.0], [0.0, 0.0]])
    cov = np.array([np.zeros((2, 2)), np.diag([1e-4, 0.0]), np.eye(2)])
    nees = metrics.position_nees(est, cov, truth)
    assert np.isnan(nees[0]) and np.isnan(nees[1])
    assert nees[2] == pytest.approx(1.0)
