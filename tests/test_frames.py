"""Frames: hand-worked cases, the eq. (3) discrepancy, round trips."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from models import frames

finite = st.floats(-1e3, 1e3, allow_nan=False)
angles = st.floats(-10.0, 10.0, allow_nan=False)


def test_pylon_straight_ahead_at_yaw_zero_is_east() -> None:
    # Facing east (yaw 0), a pylon 3 m straight ahead is lidar (0, 3): global offset (3, 0).
    np.testing.assert_allclose(frames.lidar_to_global([0.0, 3.0], 0.0), [3.0, 0.0], atol=1e-15)


def test_pylon_to_the_right_facing_north() -> None:
    # Facing north (yaw pi/2), "right" is east: lidar (2, 0) -> global (2, 0).
    np.testing.assert_allclose(
        frames.lidar_to_global([2.0, 0.0], np.pi / 2), [2.0, 0.0], atol=1e-15
    )
    # Facing west (yaw pi), straight ahead 1 m -> global (-1, 0); right 1 m -> north (0, 1).
    np.testing.assert_allclose(frames.lidar_to_global([0.0, 1.0], np.pi), [-1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(frames.lidar_to_global([1.0, 0.0], np.pi), [0.0, 1.0], atol=1e-15)


def test_first_row_of_the_real_log_points_at_the_pylon() -> None:
    # The log's first row: lidar (5.03, 4.75) at the origin facing east -> pylon near (5, -5).
    offset = frames.lidar_to_global([5.027018, 4.750492], 0.0)
    np.testing.assert_allclose(offset, [4.750492, -5.027018])


def test_report_eq3_disagrees_with_its_frames_and_pi_half_minus_theta_fixes_it() -> None:
    ahead = np.array([0.0, 4.0])
    # As printed, eq. (3) puts a pylon straight ahead of an east-facing robot to the north.
    np.testing.assert_allclose(frames.report_eq3(ahead, 0.0), [0.0, 4.0], atol=1e-15)
    assert not np.allclose(frames.report_eq3(ahead, 0.0), frames.lidar_to_global(ahead, 0.0))
    # With the angle pi/2 - theta (the lab's code) eq. (3) equals the frame composition.
    for yaw in np.linspace(-3, 3, 13):
        pts = np.array([[1.5, -2.0], [0.0, 4.0], [3.0, 0.5]])
        np.testing.assert_allclose(
            frames.report_eq3(pts, np.pi / 2 - yaw), frames.lidar_to_global(pts, yaw), atol=1e-12
        )


def test_compass_degrees_clockwise_to_yaw() -> None:
    np.testing.assert_allclose(
        frames.compass_deg_to_yaw([0.0, 90.0, 180.0, 270.0]),
        [0.0, -np.pi / 2, -np.pi, np.pi / 2],
        atol=1e-12,
    )


def test_wrap_angle_range() -> None:
    w = frames.wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi, 7.0, -7.0]))
    assert np.all(w >= -np.pi) and np.all(w < np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos([np.pi, -np.pi, 3 * np.pi, 7.0, -7.0]), atol=1e-12)


def test_rotation_matrix_matches_body_to_global() -> None:
    yaw = np.array([0.3, -1.2])
    pts = np.array([[1.0, 2.0], [-0.5, 0.25]])
    np.testing.assert_allclose(
        np.einsum("nij,nj->ni", frames.rotation(yaw), pts),
        frames.body_to_global(pts, yaw),
        atol=1e-14,
    )


@given(finite, finite, angles)
def test_round_trips(x: float, y: float, yaw: float) -> None:
    p = np.array([x, y])
    np.testing.assert_allclose(
        frames.global_to_lidar(frames.lidar_to_global(p, yaw), yaw),
        p,
        atol=1e-9 * (1 + abs(x) + abs(y)),
    )
    np.testing.assert_allclose(frames.body_to_lidar(frames.lidar_to_body(p)), p)
    np.testing.assert_allclose(
        frames.global_to_body(frames.body_to_global(p, yaw), yaw),
        p,
        atol=1e-9 * (1 + abs(x) + abs(y)),
    )
    # Rotations preserve length.
    assert np.isclose(
        np.linalg.norm(frames.lidar_to_global(p, yaw)), np.hypot(x, y), rtol=1e-12, atol=1e-12
    )
