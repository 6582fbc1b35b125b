"""The compiled fast subtractive clustering (:mod:`estimators.compiled.subtractive`) against
the numpy :func:`estimators.extraction.subtractive`: the same particle on random clouds,
hand-computed potentials, and the compiled PF episode with it equal to the numpy path fed the
same draws."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from datasets.types import Episode
from estimators import extraction as ex
from estimators import resampling, run_filter
from estimators.compiled import compiled_extractor, compiled_support
from estimators.compiled import subtractive as _subtractive
from eval import metrics
from eval.runner import make_rng
from models import SeedMotion, SeedPylonMeasurement
from models.base import POSE_SPACE
from models.errors import EstimationError
from tests.test_compiled import (
    BOX_PRIOR,
    CountingCompiledPF,
    CountingPF,
    compare_steps,
    make_pf,
    run,
)


def numpy_rows(pos: np.ndarray, w: np.ndarray, radius: float, m: int) -> np.ndarray:
    """The numpy method's candidate set (as :func:`extraction.subtractive` forms it)."""
    if pos.shape[0] <= m:
        return np.arange(pos.shape[0])
    rank = ex._grid_ranking(pos, w, radius)
    return np.sort(np.argpartition(-rank, m - 1)[:m])


def check_same_pick(p: np.ndarray, w: np.ndarray, radius: float, m: int) -> None:
    """Compiled pick == numpy pick, or (documented) a tie to rounding level explains it."""
    pos = np.ascontiguousarray(p[:, :2])
    got = _subtractive.subtractive_pick(pos[:, 0], pos[:, 1], w, radius, m)
    want = ex.subtractive(p, w, POSE_SPACE, radius=radius, candidates=m)
    if np.array_equal(p[got], want):
        return
    pot = ex.subtractive_potentials(pos, w, radius)
    i_want = int(np.flatnonzero((p == want).all(axis=1))[0])
    rows_c = _subtractive.candidate_rows(pos[:, 0], pos[:, 1], w, radius, m)
    rows_n = numpy_rows(pos, w, radius, m)
    if np.array_equal(rows_c, rows_n):
        # Same candidates: the two potentials must tie to rounding.
        assert pot[got] == pytest.approx(pot[i_want], rel=1e-12, abs=1e-300)
    else:
        # Different candidates: only through rank ties at the cut (to rounding).
        rank = ex._grid_ranking(pos, w, radius)
        cut = np.sort(rank)[-m]
        for i in np.setxor1d(rows_c, rows_n):
            assert rank[i] == pytest.approx(cut, rel=1e-9, abs=1e-300)


@st.composite
def clouds(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, float, int]:
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(1, 700))
    m = draw(st.sampled_from([1, 2, 8, 64, 200]))
    spread = draw(st.sampled_from([1e-4, 0.02, 0.3, 3.0, 40.0]))
    radius = draw(st.sampled_from([0.01, 0.1, 0.3, 1.0, 5.0]))
    zeros = draw(st.sampled_from([0.0, 0.3, 0.9]))
    two = draw(st.booleans())
    rng = np.random.default_rng(seed)
    p = np.column_stack(
        [
            rng.normal(5.0, spread, n),
            rng.normal(-5.0, spread * rng.uniform(0.1, 3.0), n),
            rng.uniform(-np.pi, np.pi, n),
        ]
    )
    if two:
        p[: n // 3, :2] += 4.0 * spread
    w = rng.dirichlet(np.ones(n)) if n > 1 else np.ones(1)
    w[rng.random(n) < zeros] = 0.0
    if w.sum() == 0.0:
        w[rng.integers(n)] = 1.0
    return p, w / w.sum(), radius, m


@settings(max_examples=250, deadline=None)
@given(clouds())
def test_same_pick_as_numpy_on_random_clouds(cloud: tuple[np.ndarray, np.ndarray, float, int]):
    check_same_pick(*cloud)


def test_same_pick_on_seed_pf_clouds(short_episode: Episode) -> None:
    """Real filter clouds (compact, converging): the same particle every 20 steps."""
    pf = make_pf(1000, False)
    pf.reset(BOX_PRIOR, np.random.default_rng(3))
    ep = short_episode
    checked = 0
    for k in range(1, 200):
        rows = np.asarray(ep.measurements[k], dtype=float).reshape(-1, 2)
        pf.step(float(ep.dt[k]), np.asarray(ep.controls[k]), rows[np.isfinite(rows).all(1)])
        if k % 20 == 0:
            p, lw = pf.belief()
            w = np.exp(lw - lw.max())
            check_same_pick(p, w / w.sum(), 0.3, 64)
            checked += 1
    assert checked == 9


def test_grid_ranking_and_taps_match_numpy() -> None:
    from scipy.ndimage._filters import _gaussian_kernel1d

    assert _subtractive.MAX_GRID == ex.MAX_GRID
    for sigma in (0.5, 1.3, 3.9593):
        r = int(3.5 * sigma + 0.5)
        np.testing.assert_allclose(
            _subtractive.gaussian_taps(sigma), _gaussian_kernel1d(sigma, 0, r), rtol=1e-14
        )
    rng = np.random.default_rng(5)
    for spread, radius in ((0.1, 0.3), (5.0, 0.3), (1e-3, 0.5), (0.3, 0.01)):
        pos = rng.normal(0.0, spread, (500, 2))
        w = rng.dirichlet(np.ones(500))
        want = ex._grid_ranking(pos, w, radius)
        got = _subtractive.grid_ranking(pos[:, 0].copy(), pos[:, 1].copy(), w, radius)
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-14 * want.max())


@settings(max_examples=150, deadline=None)
@given(clouds(), st.booleans())
def test_two_stage_potentials_give_the_exact_argmax(
    cloud: tuple[np.ndarray, np.ndarray, float, int], duplicates: bool
) -> None:
    """The screened potentials are within their stated error of the exact ones, and the
    two-stage pick is the exact argmax (the first on ties), also with exact ties."""
    p, w, radius, m = cloud
    x, y = p[:, 0].copy(), p[:, 1].copy()
    if duplicates:
        x[: len(x) // 2], y[: len(y) // 2] = x[0], y[0]
    rows = _subtractive.candidate_rows(x, y, w, radius, m)
    exact = _subtractive.potentials(x, y, w, radius, rows)
    screened = _subtractive.screened_potentials(x, y, w, radius, rows)
    rho = _subtractive.SCREEN_REL + 2 * len(x) * 2.0**-53
    assert np.all(np.abs(screened - exact) <= rho * exact)
    assert _subtractive.best_row(x, y, w, radius, rows) == rows[int(np.argmax(exact))]


def test_screening_exponential_and_quickselect() -> None:
    xs = -np.linspace(0.0, 700.0, 400_001)
    got = np.array([_subtractive._exp_screen(v) for v in xs[::7]])
    assert np.max(np.abs(got / np.exp(xs[::7]) - 1.0)) < _subtractive.SCREEN_REL
    rng = np.random.default_rng(2)
    for a in (rng.random(1000), rng.integers(0, 5, 300).astype(float), np.ones(7), np.ones(1)):
        for k in {0, len(a) // 2, len(a) - 1}:
            assert _subtractive.kth_smallest(a.copy(), k) == np.partition(a, k)[k]
    rank = np.array([0.5, 0.9, 0.5, 0.1, 0.9, 0.5])
    assert _subtractive.top_rows(rank, 3).tolist() == [0, 1, 4]  # 0.5 tie: lowest index
    assert _subtractive.top_rows(rank, 6).tolist() == list(range(6))


def test_hand_computed_potentials() -> None:
    # r_a = 1: alpha = 4. Particles (0,0) (0.5,0) (0,1) (3,3), weights .4 .3 .2 .1.
    x = np.array([0.0, 0.5, 0.0, 3.0])
    y = np.array([0.0, 0.0, 1.0, 3.0])
    w = np.array([0.4, 0.3, 0.2, 0.1])
    e = math.exp
    want = [
        0.4 + 0.3 * e(-1) + 0.2 * e(-4) + 0.1 * e(-72),
        0.4 * e(-1) + 0.3 + 0.2 * e(-5) + 0.1 * e(-4 * (2.5**2 + 9)),
        0.4 * e(-4) + 0.3 * e(-5) + 0.2 + 0.1 * e(-4 * 13),
        0.4 * e(-72) + 0.3 * e(-4 * (2.5**2 + 9)) + 0.2 * e(-52) + 0.1,
    ]
    got = _subtractive.potentials(x, y, w, 1.0, np.arange(4))
    np.testing.assert_allclose(got, want, rtol=1e-14)
    assert _subtractive.subtractive_pick(x, y, w, 1.0, 64) == 0  # P_0 = 0.5111 is the largest
    # A light particle between two heavy ones wins with a wide radius: (0,0) .35, (1,0) .3,
    # (2,0) .35, r_a = 4 (alpha = 1/4): P_1 = .3 + .7 e^-.25 = .8452 > P_0 = .35 + .3 e^-.25
    # + .35 e^-1 = .7124; with r_a = 1 the heavy ends win (P_0 = .35 + .3 e^-4 + ... = .3555).
    x3, y3, w3 = np.array([0.0, 1.0, 2.0]), np.zeros(3), np.array([0.35, 0.3, 0.35])
    assert _subtractive.subtractive_pick(x3, y3, w3, 4.0, 64) == 1
    assert _subtractive.subtractive_pick(x3, y3, w3, 1.0, 64) == 0  # P_0 = P_2: lower index
    # The -700 clip: two particles 100 r_a apart; exp(-40000) is clipped to exp(-700).
    far = _subtractive.potentials(np.array([0.0, 100.0]), np.zeros(2), np.array([0.5, 0.5]), 1.0,
                                  np.arange(2))  # fmt: skip
    np.testing.assert_allclose(far, 0.5 + 0.5 * math.exp(-700.0), rtol=1e-15)


def test_candidates_through_the_grid() -> None:
    """N > candidates: a tight heavy pair and two isolated particles; with 2 candidates the
    grid ranks the pair first and the exact potentials pick its heavier member."""
    x = np.array([10.0, 0.0, 0.02, 5.0])
    y = np.array([10.0, 0.0, 0.0, -3.0])
    w = np.array([0.2, 0.25, 0.35, 0.2])
    rows = _subtractive.candidate_rows(x, y, w, 0.3, 2)
    assert rows.tolist() == [1, 2]
    assert _subtractive.subtractive_pick(x, y, w, 0.3, 2) == 2
    # Exact rank ties at the cut go to the lower index: six coincident particles.
    same = np.zeros(6)
    assert _subtractive.candidate_rows(same, same, np.full(6, 1 / 6), 0.3, 4).tolist() == [
        0,
        1,
        2,
        3,
    ]
    assert _subtractive.subtractive_pick(same, same, np.full(6, 1 / 6), 0.3, 4) == 0


def test_subtractive_pick_checks_its_arrays() -> None:
    with pytest.raises(ValueError, match="one length"):
        _subtractive.subtractive_pick(np.zeros(3), np.zeros(2), np.ones(3), 0.3, 4)
    with pytest.raises(ValueError, match="no particles"):
        _subtractive.subtractive_pick(np.zeros(0), np.zeros(0), np.ones(0), 0.3, 4)
    with pytest.raises(ValueError, match="weights"):
        _subtractive.subtractive_pick(np.zeros(3), np.zeros(3), np.array([1.0, np.nan, 0]), 0.3, 2)
    with pytest.raises(ValueError, match="candidates"):
        _subtractive.subtractive_pick(np.zeros(3), np.zeros(3), np.ones(3), 0.3, 0)
    # Non-finite positions (the numpy method raises): no grid, the ranks are the weights, and
    # nothing is indexed outside the arrays.
    x = np.array([0.0, np.nan, 1.0, 2.0, np.inf])
    w = np.array([0.1, 0.2, 0.3, 0.25, 0.15])
    np.testing.assert_array_equal(_subtractive.grid_ranking(x, np.zeros(5), w, 0.3), w)
    for bad in (np.array([0.0, 1.0, 2.0, np.nan, 3.0]), np.array([0.0, 1.0, -np.inf, 2.0, 3.0])):
        np.testing.assert_array_equal(_subtractive.grid_ranking(np.zeros(5), bad, w, 0.3), w)
        np.testing.assert_array_equal(_subtractive.grid_ranking(bad, np.zeros(5), w, 0.3), w)
    assert _subtractive.candidate_rows(x, np.zeros(5), w, 0.3, 2).tolist() == [2, 3]


# -- inside the compiled PF ---------------------------------------------------------------------


def test_compiled_extractor_accepts_make_partials() -> None:
    assert compiled_extractor(ex.subtractive) == ("subtractive", {})
    assert compiled_extractor(ex.make("subtractive", radius=0.5, candidates=10)) == (
        "subtractive",
        {"radius": 0.5, "candidates": 10},
    )
    assert compiled_extractor(ex.make("mean")) == ("mean", {})
    assert compiled_extractor(ex.subtractive_exact) is None
    assert compiled_extractor(ex.make("subtractive_exact", radius=0.5)) is None
    assert compiled_extractor(functools.partial(ex.subtractive, np.zeros((1, 3)))) is None
    assert compiled_extractor(functools.partial(ex.subtractive, colour=1)) is None
    with pytest.raises(EstimationError, match="radius must be > 0"):
        compiled_extractor(functools.partial(ex.subtractive, radius=-1.0))
    motion, meas = SeedMotion(mean_speed=0.4), SeedPylonMeasurement()
    rs = resampling.systematic
    assert compiled_support(motion, meas, rs, ex.make("subtractive", radius=0.2)) is None
    assert "subtractive_exact" in str(compiled_support(motion, meas, rs, ex.subtractive_exact))
    pf = make_pf(50, True, extractor=ex.make("subtractive", candidates=8))
    assert pf.uses_compiled


@pytest.mark.parametrize(
    ("n", "extractor", "threshold"),
    [
        (3000, "subtractive", None),  # two chunks, the last partial
        (40, "subtractive", 0.5),  # N below candidates: every particle is one
    ],
)
def test_episode_identical_to_numpy_with_the_same_draws(
    n: int, extractor: str, threshold: float | None, short_episode: Episode
) -> None:
    compare_steps(short_episode, n, "systematic", extractor, threshold, k=8)


def test_episode_with_options_identical_to_numpy(short_episode: Episode) -> None:
    compare_steps(
        short_episode, 1200, "stratified", "subtractive", None, k=6,
        extractor_fn=ex.make("subtractive", radius=0.8, candidates=16),
    )  # fmt: skip


def test_whole_run_compiled_subtractive_tracks(full_episode: Episode) -> None:
    """Whole episode on the kernels: the clustering tracks as well as the weighted mean, and
    the whole-episode call equals the step-by-step one."""
    truth = full_episode.truth
    assert truth is not None
    fr = run(full_episode, 500, True, 1, extractor=ex.subtractive)
    ref = run(full_episode, 500, True, 1, extractor=ex.mean)
    np.testing.assert_array_equal(fr.covs, ref.covs)  # the same filter, another estimate
    sub_ate = np.sqrt(np.mean(metrics.ate(fr.means, truth) ** 2))
    mean_ate = np.sqrt(np.mean(metrics.ate(ref.means, truth) ** 2))
    assert sub_ate < 0.5 and abs(sub_ate - mean_ate) < 0.1, (sub_ate, mean_ate)
    step = run(full_episode, 500, True, 1, extractor=ex.subtractive, whole=False, steps=300)
    np.testing.assert_array_equal(fr.means[:300], step.means)


@pytest.mark.parametrize("compiled", [True, False])
def test_degenerate_weights_with_subtractive(compiled: bool, short_episode: Episode) -> None:
    """Every update degenerate (sigma^2 underflows: NaN log-likelihoods): the update is dropped
    on both paths and the clustering runs on the previous (uniform) weights: finite estimates,
    the same on both paths for the same draws."""
    pf = (CountingCompiledPF if compiled else CountingPF)(
        motion=SeedMotion(mean_speed=0.4),
        measurement=SeedPylonMeasurement(sigma=1e-200),
        num_particles=200,
        extractor=ex.subtractive,
    )
    assert pf.uses_compiled is compiled
    ep = short_episode
    with np.errstate(all="ignore"):
        fr = run_filter(
            pf,
            t=ep.t[:60],
            dt=ep.dt[:60],
            controls=ep.controls[:60],
            measurements=ep.measurements[:60],
            prior=BOX_PRIOR,
            rng=make_rng(0),
        )
    assert fr.recovered.sum() == pf.calls > 0
    assert not fr.updated.any()
    assert np.all(np.isfinite(fr.means))


def test_degenerate_steps_identical_with_the_same_draws(short_episode: Episode) -> None:
    with np.errstate(all="ignore"):
        compare_steps(short_episode, 300, "systematic", "subtractive", None, k=5, sigma=1e-200)
