"""Trajectory metrics and files: RPE, SE(2) Umeyama alignment, TUM files (hand-computed cases)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from eval import trajectory


def test_tum_file_matches_hand_computed_lines(tmp_path: Path) -> None:
    t = np.array([0.0, 0.5, 1.25])
    pose = np.array([[1.0, 2.0, 0.0], [np.nan, 0.0, 0.0], [-3.5, 0.25, math.pi / 2]])
    n = trajectory.write_tum(tmp_path / "est.tum", t, pose)
    assert n == 2  # the row with a missing value is left out
    lines = (tmp_path / "est.tum").read_text().splitlines()
    assert lines == [
        "# timestamp tx ty tz qx qy qz qw",
        "0.000000 1.000000 2.000000 0 0 0 0.000000000 1.000000000",
        # yaw pi/2: q = (0, 0, sin(pi/4), cos(pi/4)) = (0, 0, 0.707106781, 0.707106781)
        "1.250000 -3.500000 0.250000 0 0 0 0.707106781 0.707106781",
    ]
    tt, back = trajectory.read_tum(tmp_path / "est.tum")
    assert tt.tolist() == [0.0, 1.25]
    assert back[1] == pytest.approx([-3.5, 0.25, math.pi / 2], abs=1e-8)


def test_tum_quaternion_is_unit_and_rotates_like_the_yaw() -> None:
    yaw = np.linspace(-3.1, 3.1, 7)
    pose = np.column_stack([np.zeros(7), np.zeros(7), yaw])
    rows = np.array([[float(v) for v in ln.split()] for ln in trajectory.tum_lines(yaw, pose)])
    q = rows[:, 4:8]  # qx qy qz qw, scipy's scalar-last order
    assert np.linalg.norm(q, axis=1) == pytest.approx(np.ones(7))
    assert Rotation.from_quat(q).as_euler("zyx")[:, 0] == pytest.approx(yaw, abs=1e-8)


def test_rpe_hand_computed_two_windows() -> None:
    # truth drives 1 m east per step; the estimate's second step is 0.1 m short and 0.2 rad off
    t = np.array([0.0, 1.0, 2.0])
    truth = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    est = np.array([[0.0, 0.0, 0.0], [0.9, 0.0, 0.2], [1.9, 0.0, 0.2]])
    r = trajectory.rpe(t, est, truth, 1.0, "m")
    # window (0, 1): relative motions 0.9 vs 1.0 -> 0.1 m, 0.2 rad
    # window (1, 2): estimate moves (1, 0) in a frame turned by 0.2: R(-0.2)(1, 0) =
    # (cos 0.2, -sin 0.2); the truth moves (1, 0): error sqrt((1 - cos .2)^2 + sin^2 .2)
    assert r.trans[0] == pytest.approx(0.1)
    assert r.rot[0] == pytest.approx(0.2)
    assert r.trans[1] == pytest.approx(math.hypot(1 - math.cos(0.2), math.sin(0.2)))
    assert r.rot[1] == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(r.trans[2])  # no window starts at the last step
    rt = trajectory.rpe(t, est, truth, 2.0, "s")
    assert rt.trans[0] == pytest.approx(0.1) and np.isnan(rt.trans[1:]).all()


def test_rpe_windows_follow_the_truth_path_length_and_skip_missing_truth() -> None:
    t = np.arange(6.0)
    truth = np.array([[0, 0, 0], [0.4, 0, 0], [np.nan] * 3, [1.2, 0, 0], [1.6, 0, 0], [2, 0, 0]])
    ends = trajectory.window_ends(t, truth, 1.0, "m")
    # from 0 (length 0): first with length >= 1 is step 3 (1.2); from 1 (0.4): step 4 (1.6)
    assert ends.tolist()[:2] == [3, 4]
    assert ends[5] == -1
    assert trajectory.window_ends(t, truth, 2.0, "s").tolist() == [2, 3, 4, 5, -1, -1]


def test_rpe_of_a_rigidly_moved_estimate_is_zero_where_the_ate_is_not() -> None:
    rng = np.random.default_rng(3)
    truth = np.cumsum(rng.normal(size=(50, 3)) * [0.3, 0.3, 0.1], axis=0)
    moved = trajectory.SE2(0.7, np.array([5.0, -2.0])).apply(truth)
    r = trajectory.rpe(np.arange(50.0), moved, truth, 1.0, "m")
    assert np.nanmax(r.trans) < 1e-9 and np.nanmax(r.rot) < 1e-9


@settings(max_examples=40, deadline=None)
@given(
    theta=st.floats(-3.1, 3.1),
    tx=st.floats(-50, 50),
    ty=st.floats(-50, 50),
    seed=st.integers(0, 2**16),
)
def test_umeyama_recovers_a_known_rigid_transform(
    theta: float, tx: float, ty: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    est = np.column_stack([rng.normal(size=(30, 2)) * 5, rng.uniform(-3, 3, 30)])
    truth = trajectory.SE2(theta, np.array([tx, ty])).apply(est)
    fit = trajectory.umeyama_se2(est[:, :2], truth[:, :2])
    assert math.remainder(fit.theta - theta, 2 * math.pi) == pytest.approx(0.0, abs=1e-8)
    assert fit.t == pytest.approx([tx, ty], abs=1e-6)


def test_umeyama_rotation_agrees_with_scipy_kabsch_on_noisy_points() -> None:
    rng = np.random.default_rng(0)
    est = rng.normal(size=(40, 2)) * 3
    truth = (
        trajectory.SE2(-1.1, np.array([2.0, 1.0])).apply(np.column_stack([est, np.zeros(40)]))[
            :, :2
        ]
        + rng.normal(size=(40, 2)) * 0.2
    )
    fit = trajectory.umeyama_se2(est, truth)
    a = np.column_stack([truth - truth.mean(0), np.zeros(40)])
    b = np.column_stack([est - est.mean(0), np.zeros(40)])
    rot, _ = Rotation.align_vectors(a, b)  # rotation taking b onto a (least squares)
    assert fit.theta == pytest.approx(rot.as_euler("zyx")[0], abs=1e-9)


def test_umeyama_needs_two_distinct_positions() -> None:
    with pytest.raises(ValueError, match="two distinct"):
        trajectory.umeyama_se2(np.ones((5, 2)), np.zeros((5, 2)))


def test_tum_lines_of_no_finite_pose_is_empty_and_file_has_only_the_header(
    tmp_path: Path,
) -> None:
    pose = np.full((3, 3), np.nan)
    assert trajectory.tum_lines(np.arange(3.0), pose) == []
    assert trajectory.write_tum(tmp_path / "e.tum", np.arange(3.0), pose) == 0
    assert (tmp_path / "e.tum").read_text() == trajectory.TUM_HEADER + "\n"


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-1e6, 1e6), st.floats(-1e4, 1e4), st.floats(-1e4, 1e4), st.floats(-10, 10)
        ),
        max_size=30,
    )
)
def test_tum_lines_equal_one_format_per_pose(rows: list[tuple[float, ...]]) -> None:
    a = np.array(rows, dtype=np.float64).reshape(-1, 4)
    lines = trajectory.tum_lines(a[:, 0], a[:, 1:])
    expected = [
        f"{t:.6f} {x:.6f} {y:.6f} 0 0 0 {math.sin(yaw / 2):.9f} {math.cos(yaw / 2):.9f}"
        for t, x, y, yaw in rows
    ]
    assert lines == expected
