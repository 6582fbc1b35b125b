"""Weights and resamplers: stability, ESS bounds, unbiasedness, zero weights."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimators import resampling
from estimators.weights import ess, log_sum_exp, normalize
from models.errors import EstimationError

SCHEMES = sorted(resampling.RESAMPLERS)


def test_normalize_is_stable_for_tiny_likelihoods() -> None:
    lw = np.array([-1e4, -1e4 + np.log(3.0), -np.inf])
    w, lse = normalize(lw)
    np.testing.assert_allclose(w, [0.25, 0.75, 0.0])
    assert lse == pytest.approx(-1e4 + np.log(4.0))


def test_normalize_all_minus_inf_or_nan_is_flagged_not_divided() -> None:
    w, lse = normalize(np.array([-np.inf, np.nan, -np.inf]))
    assert lse == -np.inf
    np.testing.assert_allclose(w, [1 / 3] * 3)
    assert log_sum_exp(np.array([np.nan])) == -np.inf


def test_ess_bounds() -> None:
    assert ess(np.full(10, 0.1)) == pytest.approx(10.0)
    assert ess(np.eye(1, 10, 4)[0]) == pytest.approx(1.0)
    assert ess(np.array([0.5, 0.5, 0.0, 0.0])) == pytest.approx(2.0)


@pytest.mark.parametrize("name", SCHEMES)
def test_one_hot_and_uniform(name: str, rng: np.random.Generator) -> None:
    scheme = resampling.get(name)
    one_hot = np.zeros(7)
    one_hot[3] = 1.0
    assert np.all(scheme(rng, one_hot, 7) == 3)
    idx = scheme(rng, np.full(8, 1 / 8), 8)
    assert idx.shape == (8,) and idx.dtype == np.int64
    if name != "multinomial":  # every low-variance scheme keeps each particle exactly once
        assert sorted(idx.tolist()) == list(range(8))


@pytest.mark.parametrize("name", SCHEMES)
def test_zero_weight_never_selected(name: str, rng: np.random.Generator) -> None:
    w = np.array([0.0, 0.5, 0.0, 0.5, 0.0])
    for _ in range(200):
        idx = resampling.get(name)(rng, w, 5)
        assert set(idx.tolist()) <= {1, 3}


@pytest.mark.parametrize("name", SCHEMES)
def test_unbiased_copy_counts(name: str) -> None:
    """Mean copy count of particle i is N w_i, within 5 Monte Carlo standard errors."""
    rng = np.random.default_rng(2024)
    w = np.array([0.05, 0.3, 0.15, 0.0, 0.4, 0.1])
    n, reps = len(w), 20_000
    counts = np.zeros((reps, n))
    for r in range(reps):
        counts[r] = np.bincount(resampling.get(name)(rng, w, n), minlength=n)
    mean = counts.mean(axis=0)
    # Multinomial has the largest variance, N w (1 - w); it bounds every scheme's error.
    se = np.sqrt(n * w * (1 - w) / reps)
    assert np.all(np.abs(mean - n * w) <= 5 * se + 1e-12), (mean, n * w)


def test_multinomial_matches_weights_tiny_n() -> None:
    rng = np.random.default_rng(5)
    w = np.array([0.2, 0.8])
    idx = resampling.multinomial(rng, w, 100_000)
    assert abs(np.mean(idx == 1) - 0.8) < 5 * np.sqrt(0.16 / 100_000)


def test_low_variance_schemes_no_worse_than_multinomial() -> None:
    rng = np.random.default_rng(99)
    w = rng.dirichlet(np.ones(50))
    var = {}
    for name in SCHEMES:
        counts = np.array(
            [np.bincount(resampling.get(name)(rng, w, 50), minlength=50) for _ in range(3000)]
        )
        var[name] = counts.var(axis=0).sum()
    for name in ("systematic", "stratified", "residual"):
        assert var[name] <= var["multinomial"] * 1.02, var


def test_matches_filterpy_distribution() -> None:
    """Our systematic scheme and filterpy's give the same copy-count distribution."""
    from filterpy.monte_carlo import systematic_resample

    w = np.array([0.1, 0.25, 0.05, 0.6])
    rng = np.random.default_rng(3)
    ours = np.array(
        [np.bincount(resampling.systematic(rng, w, 4), minlength=4) for _ in range(4000)]
    )
    np.random.seed(3)  # noqa: NPY002 - filterpy draws from the global RNG; only this test touches it
    theirs = np.array([np.bincount(systematic_resample(w), minlength=4) for _ in range(4000)])
    # Systematic counts are floor or ceil of N w: both must share the support and the mean.
    for c in (ours, theirs):
        assert np.all((c >= np.floor(4 * w)) & (c <= np.ceil(4 * w)))
    np.testing.assert_allclose(ours.mean(axis=0), theirs.mean(axis=0), atol=0.05)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(0.0, 1.0, allow_nan=False), min_size=1, max_size=40).filter(
        lambda v: sum(v) > 1e-9
    ),
    st.integers(1, 60),
    st.sampled_from(SCHEMES),
    st.integers(0, 2**32 - 1),
)
def test_properties(raw: list[float], m: int, name: str, seed: int) -> None:
    w = np.asarray(raw) / np.sum(raw)
    idx = resampling.get(name)(np.random.default_rng(seed), w, m)
    assert idx.shape == (m,)
    assert np.all((idx >= 0) & (idx < len(w)))
    assert np.all(w[idx] > 0)
    if name == "systematic":
        counts = np.bincount(idx, minlength=len(w))
        assert np.all(counts >= np.floor(m * w - 1e-9)) and np.all(counts <= np.ceil(m * w + 1e-9))
    assert 1.0 - 1e-9 <= ess(w) <= len(w) + 1e-9


def test_unknown_name_lists_valid() -> None:
    with pytest.raises(
        EstimationError, match="valid: multinomial, residual, stratified, systematic"
    ):
        resampling.get("bogus")


@pytest.mark.parametrize(
    ("ours", "theirs"),
    [
        ("multinomial", "multinomial_resample"),
        ("stratified", "stratified_resample"),
        ("systematic", "systematic_resample"),
    ],
)
def test_copy_count_distribution_matches_filterpy(ours: str, theirs: str) -> None:
    """Same copy-count means (5 standard errors) and variances (within 15%) as filterpy's."""
    import filterpy.monte_carlo as mc

    w = np.array([0.02, 0.18, 0.3, 0.05, 0.25, 0.2])
    n, reps = len(w), 6000
    rng = np.random.default_rng(11)
    a = np.array([np.bincount(resampling.get(ours)(rng, w, n), minlength=n) for _ in range(reps)])
    np.random.seed(11)  # noqa: NPY002 - filterpy draws from the global RNG; only these tests do
    fp = getattr(mc, theirs)
    b = np.array([np.bincount(fp(w), minlength=n) for _ in range(reps)])
    se = np.sqrt(n * w * (1 - w) / reps)
    assert np.all(np.abs(a.mean(axis=0) - b.mean(axis=0)) <= 5 * np.sqrt(2) * se + 1e-12)
    va, vb = a.var(axis=0).sum(), b.var(axis=0).sum()
    assert abs(va - vb) <= 0.15 * vb, (va, vb)


def test_residual_is_unbiased_where_filterpys_is_not() -> None:
    """filterpy 2.0's residual_resample takes the residual as ``w - floor(N w)`` (it should be
    ``N w - floor(N w)``), so particles with N w < 1 are never drawn; ours keeps N w_i."""
    w = np.array([0.1, 0.25, 0.05, 0.6])
    rng = np.random.default_rng(8)
    ours = np.array([np.bincount(resampling.residual(rng, w, 4), minlength=4) for _ in range(8000)])
    np.testing.assert_allclose(ours.mean(axis=0), 4 * w, atol=5 * np.sqrt(4 * 0.25 / 8000))
    # The deterministic part: floor(N w) copies always.
    assert np.all(ours >= np.floor(4 * w))
