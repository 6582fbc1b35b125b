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


def test_running_rmse_leaves_out_missing_errors() -> None:
    # One step without truth (NaN) used to make every later value NaN in steps.csv while the
    # report's curve skipped it; now both use this NaN-tolerant form: eq. (6) over the finite
    # errors so far, NaN until the first one.
    r = metrics.running_rmse(np.array([np.nan, 3.0, np.nan, 4.0]))
    assert np.isnan(r[0])
    np.testing.assert_allclose(r[1:], [3.0, 3.0, np.sqrt(12.5)])


def test_trajectory_metrics_by_name_on_a_hand_case() -> None:
    from datasets.types import Episode, Scenario

    n = 3
    truth = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 3.0]])
    scen = Scenario(
        landmarks=np.zeros((1, 2)),
        expected_path=np.array([[0.0, 0.0], [10.0, 0.0]]),
        start_pose=np.zeros(3),
    )
    ep = Episode(
        name="hand",
        source="hand",
        t=np.arange(n, dtype=float),
        dt=np.ones(n),
        controls=[np.zeros(3)] * n,
        measurements=[np.zeros((0, 2))] * n,
        scenario=scen,
        truth=truth,
    )
    poses = np.array([[0.0, 3.0, 0.0], [1.0, 0.0, 0.5], [2.0, -4.0, -3.0]])
    # Errors: path 3, 0, 4; position 3, 0, 4; heading 0, 0.5, 2 pi - 6.
    assert metrics.trajectory_metric("path_rmse", poses, ep) == pytest.approx(np.sqrt(25 / 3))
    assert metrics.trajectory_metric("ate_rmse", poses, ep) == pytest.approx(np.sqrt(25 / 3))
    assert metrics.trajectory_metric("ate_max", poses, ep) == pytest.approx(4.0)
    assert metrics.trajectory_metric("final_ate", poses, ep) == pytest.approx(4.0)
    head = np.sqrt((0.25 + (2 * np.pi - 6.0) ** 2) / 3)
    assert metrics.trajectory_metric("heading_rmse", poses, ep) == pytest.approx(head)
    no_ref = Episode(
        **{
            **ep.__dict__,
            "truth": None,
            "scenario": Scenario(landmarks=np.zeros((1, 2)), start_pose=np.zeros(3)),
        }
    )
    assert all(
        metrics.trajectory_metric(k, poses, no_ref) is None for k in metrics.TRAJECTORY_METRICS
    )
    # The grader scores with the same functions.
    from eval.grading.grader import metric_value

    assert metric_value("ate_max", poses, ep) == metrics.trajectory_metric("ate_max", poses, ep)
