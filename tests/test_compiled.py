"""The compiled PF path against the numpy path: identical with the same draws, statistically
equal otherwise, reproducible per seed whatever the number of threads."""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from datasets.types import Episode
from estimators import ParticleFilter, Prior, _kernels, resampling, run_filter
from estimators import extraction as ex
from estimators.run import FilterResult
from estimators.weights import ess, log_sum_exp, normalize
from eval import metrics
from eval.runner import make_rng
from models import SeedMotion, SeedPylonMeasurement
from models.errors import EstimationError

SCHEMES = sorted(resampling.RESAMPLERS)
BOX_PRIOR = Prior(kind="unknown", pose=np.array([5.0, -5.0, 0.05]), box=(-1.0, 11.0, -11.0, 1.0))


class StreamRng:
    """A stand-in ``Generator`` that hands the numpy path the compiled path's next draws.

    Built from a *copy* of the compiled filter's streams before a step: ``uniform`` and
    ``standard_normal`` give the predict draws; ``random`` gives what the compiled resampler
    draws for ``scheme`` (systematic and residual: the resampling stream; stratified and
    multinomial: each output chunk's stream after its predict draws).
    """

    def __init__(self, streams: np.ndarray, n: int, scheme: str) -> None:
        self.streams = streams
        self.n = n
        self.scheme = scheme
        self.uni, self.nrm = _kernels.draws(streams, n)
        self.n_chunks = (n + _kernels.CHUNK - 1) // _kernels.CHUNK

    def uniform(self, low: float, high: float, size: int) -> np.ndarray:
        assert size == self.n
        return low + (high - low) * self.uni

    def standard_normal(self, size: int) -> np.ndarray:
        assert size == self.n
        return self.nrm

    def random(self, size: int | None = None) -> Any:
        rs = self.streams[self.n_chunks]
        if size is None:
            return _kernels._next(rs)
        if self.scheme == "residual":
            return np.array([_kernels._next(rs) for _ in range(size)])
        assert size == self.n
        out = np.empty(size)
        for j in range(size):
            out[j] = _kernels._next(self.streams[j // _kernels.CHUNK])
        return out


def make_pf(n: int, compiled: bool | str, sigma: float = 0.1, **kw: Any) -> ParticleFilter:
    return ParticleFilter(
        motion=SeedMotion(mean_speed=0.4),
        measurement=SeedPylonMeasurement(sigma=sigma),
        num_particles=n,
        compiled=compiled,
        **kw,
    )


def steps_of(ep: Episode, k: int) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """The first ``k`` steps of an episode, with one measurement dropped (a predict-only step)."""
    out = []
    for j in range(1, k + 1):
        rows = np.asarray(ep.measurements[j], dtype=np.float64).reshape(-1, 2)
        rows = rows[np.all(np.isfinite(rows), axis=1)]
        if j == 3:
            rows = rows[:0]
        out.append((float(ep.dt[j]), np.asarray(ep.controls[j]), rows))
    return out


def compare_steps(
    ep: Episode,
    n: int,
    scheme: str,
    extractor: str,
    threshold: float | None,
    k: int = 6,
    extractor_fn: Any = None,
    sigma: float = 0.1,
) -> None:
    kw = {
        "resampler": resampling.get(scheme),
        "extractor": ex.get(extractor) if extractor_fn is None else extractor_fn,
        "resample_threshold": threshold,
    }
    pc, pn = make_pf(n, True, sigma, **kw), make_pf(n, False, sigma, **kw)
    pc.reset(BOX_PRIOR, np.random.default_rng(4))
    pn.reset(BOX_PRIOR, np.random.default_rng(4))
    np.testing.assert_array_equal(pc.particles, pn.particles)
    for dt, u, rows in steps_of(ep, k):
        pn._rng = StreamRng(pc._cstate["streams"].copy(), n, scheme)  # type: ignore[assignment]
        oc, on = pc.step(dt, u, rows), pn.step(dt, u, rows)
        assert (oc.updated, oc.resampled, oc.recovered) == (on.updated, on.resampled, on.recovered)
        np.testing.assert_allclose(oc.mean, on.mean, rtol=1e-10, atol=1e-10)
        assert oc.cov is not None and on.cov is not None
        np.testing.assert_allclose(oc.cov, on.cov, rtol=1e-7, atol=1e-10)
        assert oc.ess == pytest.approx(on.ess, rel=1e-9)
        if on.updated:
            assert oc.log_likelihood == pytest.approx(on.log_likelihood, abs=1e-8)
        else:
            assert np.isnan(oc.log_likelihood)
        np.testing.assert_allclose(pc.particles, pn.particles, rtol=1e-11, atol=1e-11)
        pb_c, pb_n = pc.belief()[1], pn.belief()[1]
        np.testing.assert_allclose(pb_c, pb_n, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_identical_to_numpy_with_the_same_draws(scheme: str, short_episode: Episode) -> None:
    # 5000 particles: three chunks, the last one partial.
    compare_steps(short_episode, 5000, scheme, "max_weight", None)


@pytest.mark.parametrize("extractor", ["mean", "max_weight"])
def test_identical_with_threshold_and_extractors(extractor: str, short_episode: Episode) -> None:
    compare_steps(short_episode, 3000, "systematic", extractor, 0.5, k=8)


def test_identical_on_the_parallel_kernels(short_episode: Episode) -> None:
    compare_steps(short_episode, _kernels.PARALLEL_MIN + 1000, "stratified", "mean", None, k=3)


def test_building_blocks_match_numpy() -> None:
    rng = np.random.default_rng(1)
    for lw in (
        rng.normal(size=50) * 300.0,
        np.array([-1e4, -1e4 + np.log(3.0), -np.inf]),
        np.array([-np.inf, np.nan, -np.inf]),
    ):
        assert _kernels.log_sum_exp(lw) == pytest.approx(log_sum_exp(lw), rel=1e-12)
        wk, lk = _kernels.normalize(lw)
        wn, ln = normalize(lw)
        np.testing.assert_allclose(wk, wn, rtol=1e-12, atol=1e-300)
        assert lk == pytest.approx(ln, rel=1e-12)
        assert _kernels.ess(wk) == pytest.approx(ess(wn), rel=1e-12)
    w = rng.dirichlet(np.ones(40))
    u = rng.random(40)
    out = np.empty(40, dtype=np.int64)
    _kernels.inverse_cdf(_kernels.cumulative(w), u, out)
    np.testing.assert_array_equal(out, resampling._inverse_cdf(u, w))
    _kernels.systematic_from(_kernels.cumulative(w), 0.3, 40, out)
    np.testing.assert_array_equal(out, resampling._inverse_cdf((np.arange(40) + 0.3) / 40, w))
    # Hand-computed: weights (0.1, 0.25, 0.65), 4 samples at (j + 0.5)/4 = .125 .375 .625 .875.
    out4 = np.empty(4, dtype=np.int64)
    _kernels.systematic_from(_kernels.cumulative(np.array([0.1, 0.25, 0.65])), 0.5, 4, out4)
    assert out4.tolist() == [1, 2, 2, 2]
    det, rest, res = _kernels.residual_counts(np.array([0.1, 0.25, 0.65]), 4)
    assert det.tolist() == [1, 2, 2] and rest == 1
    np.testing.assert_allclose(res, np.array([0.4, 0.0, 0.6]) / 1.0)


def test_random_streams_are_uniform_and_normal() -> None:
    """KS tests of the kernel's own generator (xoshiro256+ and the ziggurat), fixed seed."""
    streams = _kernels.new_streams(np.random.default_rng(8), 1)
    u = np.empty(200_000)
    z = np.empty(200_000)
    _kernels.draw_chunk(streams[0], 200_000, u, z)
    assert stats.kstest(u, "uniform").pvalue > 1e-3
    assert stats.kstest(z, "norm").pvalue > 1e-3
    assert abs(z.mean()) < 5 / np.sqrt(2e5) and abs(z.var() - 1) < 5 * np.sqrt(2 / 2e5)
    # Tails beyond the ziggurat's base strip (r = 3.44) exist with the right frequency.
    tail = np.mean(np.abs(z) > 3.5)
    p = 2 * stats.norm.sf(3.5)
    assert abs(tail - p) < 5 * np.sqrt(p / 2e5)


def run(
    ep: Episode,
    n: int,
    compiled: bool,
    seed: int,
    whole: bool = True,
    steps: int | None = None,
    **kw: Any,
) -> FilterResult:
    pf = make_pf(n, compiled, **kw)
    k = steps or ep.n_steps
    return run_filter(
        pf,
        t=ep.t[:k],
        dt=ep.dt[:k],
        controls=ep.controls[:k],
        measurements=ep.measurements[:k],
        prior=BOX_PRIOR,
        rng=make_rng(seed),
        snapshot_every=40,
        whole_episode=whole,
    )


def assert_same(a: FilterResult, b: FilterResult) -> None:
    for name in ("means", "covs", "ess", "log_likelihood", "resampled", "updated", "recovered"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.snapshots.keys() == b.snapshots.keys()
    for k in a.snapshots:
        np.testing.assert_array_equal(a.snapshots[k].particles, b.snapshots[k].particles)  # type: ignore[arg-type]


def test_whole_episode_equals_step_by_step(short_episode: Episode) -> None:
    a = run(short_episode, 500, True, 3, whole=True)
    b = run(short_episode, 500, True, 3, whole=False)
    assert_same(a, b)
    assert sorted(a.snapshots) == [*range(0, 400, 40), 399]


def test_same_seed_same_run_whatever_the_threads(
    short_episode: Episode, monkeypatch: pytest.MonkeyPatch
) -> None:
    n = _kernels.PARALLEL_MIN + 3000
    ep = short_episode
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = run(ep, n, True, 5, steps=90, resampler=resampling.multinomial)
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = run(ep, n, True, 5, steps=90, resampler=resampling.multinomial)
    finally:
        numba.set_num_threads(before)
    assert_same(one, many)
    # And the serial kernels give the same numbers as the parallel ones.
    monkeypatch.setattr(_kernels, "PARALLEL_MIN", 10**9)
    assert_same(run(ep, n, True, 5, steps=90, resampler=resampling.multinomial), one)
    other = run(ep, n, True, 6, steps=90, resampler=resampling.multinomial)
    assert not np.array_equal(other.means, one.means)


def test_statistically_equal_to_numpy(full_episode: Episode) -> None:
    """Path RMSE over 8 seeds each: the means agree within 4 standard errors (N = 200)."""
    ep = full_episode
    assert ep.truth is not None

    def rmse(compiled: bool, seed: int) -> float:
        fr = run(ep, 200, compiled, seed, resampler=resampling.systematic)
        return metrics.rmse(metrics.ate(fr.means, ep.truth))

    c = np.array([rmse(True, s) for s in range(8)])
    n = np.array([rmse(False, s) for s in range(100, 108)])
    se = np.sqrt(c.var(ddof=1) / c.size + n.var(ddof=1) / n.size)
    assert abs(c.mean() - n.mean()) < 4 * se + 0.01, (c, n)
    assert c.max() < 0.5


def test_one_step_clouds_have_the_same_distribution(short_episode: Episode) -> None:
    """After one predict + update from the same prior, the particle clouds match (KS tests)."""
    dt, u, rows = steps_of(short_episode, 1)[0]
    clouds = []
    for compiled in (True, False):
        pf = make_pf(20_000, compiled, resampler=resampling.systematic)
        pf.reset(BOX_PRIOR, np.random.default_rng(11 if compiled else 12))
        pf.step(dt, u, rows[:0])  # predict only: the noise distributions
        clouds.append(pf.particles)
    for dim in range(3):
        assert stats.ks_2samp(clouds[0][:, dim], clouds[1][:, dim]).pvalue > 1e-3, dim


class CountingPF(ParticleFilter):
    calls: int = 0

    def _after_degenerate(self) -> None:
        self.calls += 1


@pytest.mark.parametrize("compiled", [True, False])
def test_degenerate_weights_recovered_on_both_paths(compiled: bool, short_episode: Episode) -> None:
    # sigma so small that sigma^2 underflows: every log-likelihood is NaN, every update dropped.
    pf = CountingPF(
        motion=SeedMotion(mean_speed=0.4),
        measurement=SeedPylonMeasurement(sigma=1e-200),
        num_particles=300,
        compiled=compiled,
    )
    assert pf.uses_compiled is compiled
    ep = short_episode
    with np.errstate(all="ignore"):
        fr = run_filter(
            pf,
            t=ep.t,
            dt=ep.dt,
            controls=ep.controls,
            measurements=ep.measurements,
            prior=BOX_PRIOR,
            rng=make_rng(0),
        )
    n_meas = sum(
        np.isfinite(np.asarray(m, dtype=float)).all(axis=-1).sum() > 0 for m in ep.measurements
    )
    assert int(fr.recovered.sum()) == n_meas == pf.calls
    assert not fr.updated.any() and not fr.resampled.any()
    assert np.all(np.isfinite(fr.means))


def test_dispatch_and_errors() -> None:
    class MyMotion(SeedMotion):
        pass

    auto = ParticleFilter(
        motion=MyMotion(mean_speed=0.4), measurement=SeedPylonMeasurement(), num_particles=10
    )
    assert not auto.uses_compiled
    assert make_pf(10, "auto").uses_compiled is _kernels.cache_ready()
    assert make_pf(10, True).uses_compiled
    assert not make_pf(10, False).uses_compiled
    with pytest.raises(EstimationError, match="motion model MyMotion"):
        ParticleFilter(
            motion=MyMotion(mean_speed=0.4),
            measurement=SeedPylonMeasurement(),
            num_particles=10,
            compiled=True,
        )
    with pytest.raises(EstimationError, match="extractor"):
        make_pf(10, True, extractor=lambda p, w, s: p[0])
    with pytest.raises(EstimationError, match="compiled must be"):
        make_pf(10, "yes")


def test_auto_never_waits_for_a_first_compile(monkeypatch: pytest.MonkeyPatch) -> None:
    """``auto`` takes the kernels only when they are compiled or cached (a cold cache would
    stall a short run ~30 s, e.g. in the grading sandbox's private NUMBA_CACHE_DIR)."""
    monkeypatch.setattr(_kernels, "cache_ready", lambda: False)
    assert not make_pf(10, "auto").uses_compiled
    assert make_pf(10, True).uses_compiled
    monkeypatch.setattr(_kernels, "cache_ready", lambda: True)
    assert make_pf(10, "auto").uses_compiled


def test_config_switch(short_episode: Episode, monkeypatch: pytest.MonkeyPatch) -> None:
    from eval import wiring
    from tests.test_particle_filter import seed_cfg

    monkeypatch.setattr(_kernels, "cache_ready", lambda: True)
    for value, expect in (("auto", True), (True, True), (False, False)):
        cfg = seed_cfg(50, estimator={"name": "pf", "compiled": value})
        pf = wiring.build_estimator(cfg, short_episode)
        assert isinstance(pf, ParticleFilter) and pf.uses_compiled is expect
    # An extractor without a kernel: auto falls back to numpy, true says why it cannot.
    sub = seed_cfg(50, extractor={"name": "subtractive_exact"})
    pf = wiring.build_estimator(sub, short_episode)
    assert isinstance(pf, ParticleFilter) and not pf.uses_compiled
    with pytest.raises(wiring.ConfigError, match="no compiled kernel for the extractor"):
        wiring.build_estimator(
            {**sub, "estimator": {"name": "pf", "compiled": True}}, short_episode
        )
    with pytest.raises(wiring.ConfigError, match=r"estimator\.compiled must be true or false or"):
        wiring.build_estimator(seed_cfg(50, estimator={"name": "pf", "compiled": 1}), short_episode)


@pytest.mark.parametrize("compiled", [True, False])
def test_belief_round_trip(compiled: bool) -> None:
    pf = make_pf(100, compiled)
    pf.reset(BOX_PRIOR, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    parts = np.column_stack([rng.normal(size=(100, 2)), rng.uniform(-3, 3, 100)])
    lw = rng.normal(size=100)
    pf.set_belief(parts, lw)
    got_p, got_lw = pf.belief()
    np.testing.assert_allclose(got_p, parts)
    np.testing.assert_allclose(got_lw, lw - log_sum_exp(lw), atol=1e-12)
    np.testing.assert_allclose(pf.snapshot().weights, np.exp(lw - log_sum_exp(lw)), atol=1e-12)
    with pytest.raises(EstimationError, match="set_belief"):
        pf.set_belief(parts[:5], lw[:5])


def test_prepare_pins_the_compiled_path_whatever_the_cache() -> None:
    """After prepare(), compiled='auto' runs the kernels whenever every part has one, so one
    config gives one set of numbers on every machine; parts without kernels stay on numpy."""
    from estimators import extraction
    from estimators.particle_filter import ParticleFilter
    from models import SeedMotion, SeedPylonMeasurement

    pf = ParticleFilter(
        motion=SeedMotion(mean_speed=0.4),
        measurement=SeedPylonMeasurement(),
        num_particles=64,
        compiled="auto",
    )
    assert pf.can_compile
    assert pf.prepare() >= 0.0
    assert pf.uses_compiled
    numpy_only = ParticleFilter(
        motion=SeedMotion(mean_speed=0.4),
        measurement=SeedPylonMeasurement(),
        num_particles=64,
        extractor=extraction.make("subtractive_exact"),
        compiled="auto",
    )
    assert not numpy_only.can_compile
    assert numpy_only.prepare() == 0.0 and not numpy_only.uses_compiled
    off = ParticleFilter(
        motion=SeedMotion(mean_speed=0.4),
        measurement=SeedPylonMeasurement(),
        num_particles=64,
        compiled=False,
    )
    assert off.prepare() == 0.0 and not off.uses_compiled


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.sampled_from([0.0, 0.0, 1e-300, 1e-9, 0.5, 1.0, 3.0]), min_size=1, max_size=60),
    st.lists(st.floats(min_value=0.0, max_value=1.0, exclude_max=True), min_size=1, max_size=40),
)
def test_bucket_search_is_searchsorted(weights: list[float], draws: list[float]) -> None:
    """The multinomial bucket table gives exactly the binary search's ancestors (zero weights:
    repeated cumulative values; draws on and just below bucket edges included)."""
    w = np.array(weights)
    if w.sum() == 0:
        w[-1] = 1.0
    n = len(w)
    lc = np.cumsum(w)  # one chunk: the local cumulative is the global one before scaling
    offs, fac = np.zeros(1), np.ones(1)
    tab = np.empty(n, dtype=np.int64)
    g = lc.copy()
    _kernels._global_cumulative(g, offs, fac, 1.0 / lc[-1], n)
    _kernels._bucket_table(g, n, tab)
    ref_cum = lc * (1.0 / lc[-1])  # the kernels scale by the inverse total
    ref_cum[-1] = 1.0
    np.testing.assert_array_equal(g, ref_cum)
    edges = [b / n for b in range(n)] + [np.nextafter(b / n, 0.0) for b in range(1, n)]
    for u in list(draws) + edges:
        want = min(int(np.searchsorted(ref_cum, u, side="right")), n - 1)
        assert _kernels._bucket_search(g, tab, n, u) == want
