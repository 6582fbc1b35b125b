"""Extractors: two-cluster clouds, hand potentials, fast vs exact subtractive clustering."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimators import extraction
from models.base import POSE_SPACE
from models.errors import EstimationError
from models.motion import IMU_STATE_SPACE


def two_clusters(
    rng: np.random.Generator, heavy: float = 0.65, n: int = 400
) -> tuple[np.ndarray, np.ndarray]:
    """Cluster A around (0, 0) with total weight ``heavy``, cluster B around (4, -3)."""
    k = n // 2
    a = np.column_stack([rng.normal(0.0, 0.1, (k, 2)), rng.normal(0.2, 0.02, k)])
    b = np.column_stack([rng.normal([4.0, -3.0], 0.1, (n - k, 2)), rng.normal(-0.2, 0.02, n - k)])
    w = np.concatenate([np.full(k, heavy / k), np.full(n - k, (1 - heavy) / (n - k))])
    return np.vstack([a, b]), w


@pytest.mark.parametrize("name", ["subtractive", "subtractive_exact", "max_weight"])
def test_heavier_cluster_wins(name: str) -> None:
    rng = np.random.default_rng(0)
    p, w = two_clusters(rng)
    w = w * rng.uniform(0.9, 1.1, w.size)  # max_weight's particle must lie in A too
    w /= w.sum()
    est = extraction.get(name)(p, w, POSE_SPACE)
    assert np.hypot(est[0], est[1]) < 0.3, est
    assert est.shape == (3,)


def test_mean_lands_between_the_clusters() -> None:
    p, w = two_clusters(np.random.default_rng(1))
    est = extraction.mean(p, w, POSE_SPACE)
    # 0.65 A + 0.35 B: (1.4, -1.05), far from both clusters.
    np.testing.assert_allclose(est[:2], [0.35 * 4.0, -0.35 * 3.0], atol=0.03)
    assert min(np.hypot(*est[:2]), np.hypot(est[0] - 4, est[1] + 3)) > 1.0


def test_subtractive_ignores_a_single_heavy_outlier_that_max_weight_picks() -> None:
    rng = np.random.default_rng(2)
    p, w = two_clusters(rng, heavy=0.9)
    w[-1] = 0.05  # one particle of B outweighs every particle of A
    w /= w.sum()
    assert np.hypot(*(extraction.max_weight(p, w, POSE_SPACE)[:2] - [4.0, -3.0])) < 0.5
    for fn in (extraction.subtractive, extraction.subtractive_exact):
        assert np.hypot(*fn(p, w, POSE_SPACE)[:2]) < 0.3


def test_potentials_hand_computed() -> None:
    # Three particles on a line, r_a = 1: alpha = 4; distances 0, 1, 2.
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    w = np.array([0.5, 0.25, 0.25])
    pot = extraction.subtractive_potentials(pos, w, 1.0)
    e = np.exp
    expected = [
        0.5 + 0.25 * e(-4) + 0.25 * e(-36),
        0.5 * e(-4) + 0.25 + 0.25 * e(-16),
        0.5 * e(-36) + 0.25 * e(-16) + 0.25,
    ]
    np.testing.assert_allclose(pot, expected, rtol=1e-12)
    states = np.column_stack([pos, np.zeros(3)])
    np.testing.assert_array_equal(
        extraction.subtractive_exact(states, w, POSE_SPACE, radius=1.0), states[0]
    )


def test_subtractive_reads_positions_through_pose_indices() -> None:
    rng = np.random.default_rng(3)
    p, w = two_clusters(rng)
    # The same clouds in the Lab 3 state, x at 1 and y at 3; velocities are noise.
    states = np.zeros((p.shape[0], 7))
    states[:, [1, 3, 5]] = p
    states[:, [0, 2]] = rng.normal(0, 5.0, (p.shape[0], 2))
    est = extraction.subtractive(states, w, IMU_STATE_SPACE)
    assert np.hypot(est[1], est[3]) < 0.3


def test_fast_agrees_with_exact_on_many_clouds() -> None:
    """The stated tolerance: the fast pick's exact potential is within 0.1% of the maximum.

    On clouds with one clear mode the two pick the same particle; where the top of the
    potential is flat (a converged cloud narrower than r_a) they may pick different particles
    of nearly equal potential.
    """
    rng = np.random.default_rng(4)
    same, trials = 0, 0
    for spread in (0.05, 0.15, 0.4, 1.5, 5.0):
        for _ in range(6):
            n = int(rng.integers(100, 1200))
            p = np.column_stack([rng.normal(0, spread, (n, 2)), np.zeros(n)])
            w = rng.dirichlet(np.full(n, 0.5))
            pot = extraction.subtractive_potentials(p[:, :2], w, 0.3)
            fast = extraction.subtractive(p, w, POSE_SPACE, radius=0.3)
            exact = extraction.subtractive_exact(p, w, POSE_SPACE, radius=0.3)
            i_fast = int(np.flatnonzero(np.all(p == fast, axis=1))[0])
            assert pot[i_fast] >= (1 - 1e-3) * pot.max(), (spread, n)
            same += bool(np.array_equal(fast, exact))
            trials += 1
    assert same >= 0.8 * trials, (same, trials)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 80), st.floats(0.05, 3.0), st.integers(0, 2**32 - 1))
def test_small_clouds_are_exact(n: int, radius: float, seed: int) -> None:
    # With N <= candidates every particle's exact potential is evaluated: identical picks.
    rng = np.random.default_rng(seed)
    p = np.column_stack([rng.normal(0, 1.0, (n, 2)), rng.uniform(-3, 3, n)])
    w = rng.dirichlet(np.ones(n))
    np.testing.assert_array_equal(
        extraction.subtractive(p, w, POSE_SPACE, radius=radius),
        extraction.subtractive_exact(p, w, POSE_SPACE, radius=radius),
    )


def test_degenerate_clouds() -> None:
    one = np.array([[1.0, 2.0, 0.5]])
    for name in ("subtractive", "subtractive_exact", "max_weight", "mean"):
        np.testing.assert_allclose(extraction.get(name)(one, np.ones(1), POSE_SPACE), one[0])
    # Every particle at the same place (a collapsed cloud): no division by a zero span.
    same = np.tile([3.0, -1.0, 0.1], (500, 1))
    w = np.full(500, 1 / 500)
    np.testing.assert_allclose(extraction.subtractive(same, w, POSE_SPACE), same[0])


def test_make_binds_and_validates_options() -> None:
    fn = extraction.make("subtractive", radius=0.5, candidates=8)
    p, w = two_clusters(np.random.default_rng(5))
    np.testing.assert_array_equal(
        fn(p, w, POSE_SPACE),
        extraction.subtractive(p, w, POSE_SPACE, radius=0.5, candidates=8),
    )
    assert extraction.make("mean") is extraction.mean
    assert extraction.options("subtractive") == ("radius", "candidates")
    with pytest.raises(EstimationError, match="unknown option"):
        extraction.make("max_weight", radius=1.0)
    with pytest.raises(EstimationError, match="radius"):
        extraction.make("subtractive", radius=0.0)
    with pytest.raises(EstimationError, match="candidates"):
        extraction.make("subtractive", candidates=0)
    with pytest.raises(EstimationError, match="valid: max_weight, mean, subtractive"):
        extraction.get("kmeans")
