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
from estimators import ParticleFilter, Prior, resampling, run_filter
from estimators import extraction as ex
from estimators.compiled import make_particle_filter
from estimators.compiled import resample as rk
from estimators.compiled import step as engine
from estimators.compiled import streams as rs
from estimators.compiled.filter import CompiledParticleFilter
from estimators.run import FilterResult
from estimators.weights import ess, log_sum_exp, normalize
from eval import metrics
from eval.runner import make_rng
from models import SeedMotion, SeedPylonMeasurement
from models.base import FloatArray
from models.errors import EstimationError

SCHEMES = sorted(resampling.RESAMPLERS)
BOX_PRIOR = Prior(kind="unknown", pose=np.array([5.0, -5.0, 0.05]), box=(-1.0, 11.0, -11.0, 1.0))


class StreamRng:
    """A stand-in ``Generator`` that hands the numpy path the compiled path's next draws.

    Built from a *copy* of the compiled filter's streams before a step: ``uniform`` and
    ``standard_normal`` give the predict draws (each call the next rows of the engine's
    ``U``/``Z``, in the order the motion kernel reads them: a ``(n, k)`` request takes ``k``
    rows); ``random`` gives what the compiled resampler draws for ``scheme`` (systematic and
    residual: the resampling stream; stratified and multinomial: each output chunk's stream
    after its predict draws).
    """

    def __init__(self, streams: np.ndarray, n: int, scheme: str, uniforms: int, normals: int):
        self.streams = streams
        self.n = n
        self.scheme = scheme
        self.U, self.Z = rs.draws(streams, n, uniforms, normals)
        self.iu = self.iz = 0
        self.n_chunks = rs.n_chunks(n)

    def uniform(self, low: float, high: float, size: int) -> np.ndarray:
        assert size == self.n
        self.iu += 1
        return np.asarray(low + (high - low) * self.U[self.iu - 1])

    def standard_normal(self, size: int | tuple[int, int]) -> np.ndarray:
        k = 1 if isinstance(size, int) else size[1]
        assert (size if isinstance(size, int) else size[0]) == self.n
        rows = self.Z[self.iz : self.iz + k]
        self.iz += k
        return np.asarray(rows[0] if isinstance(size, int) else rows.T.copy())

    def random(self, size: int | None = None) -> Any:
        st = self.streams[self.n_chunks]
        if size is None:
            return rs.next_uniform(st)
        if self.scheme == "residual" or size != self.n:
            return np.array([rs.next_uniform(st) for _ in range(size)])
        out = np.empty(size)
        for j in range(size):
            out[j] = rs.next_uniform(self.streams[j // rs.CHUNK])
        return out


def make_pf(
    n: int, compiled: bool | str, sigma: float = 0.1, **kw: Any
) -> ParticleFilter | CompiledParticleFilter:
    return make_particle_filter(
        motion=SeedMotion(mean_speed=0.4),
        measurement=SeedPylonMeasurement(sigma=sigma),
        num_particles=n,
        compiled=compiled,
        **kw,
    )


def same_draws(pc: Any, pn: Any, scheme: str) -> None:
    """Give the numpy filter ``pn`` the draws the compiled ``pc`` makes in its next step."""
    from estimators.compiled import dispatch

    assert pc._state is not None
    nu, nz = dispatch.draws_per_particle(pc._plan.motion)
    pn._rng = StreamRng(pc._state.streams.copy(), pc.num_particles, scheme, nu, nz)


def compare_pair(
    pc: Any, pn: Any, steps: list[tuple[float, Any, FloatArray]], scheme: str, prior: Prior
) -> None:
    """Step the compiled and the numpy filter with the same draws; every output must agree."""
    pc.reset(prior, np.random.default_rng(4))
    pn.reset(prior, np.random.default_rng(4))
    np.testing.assert_array_equal(pc.particles, pn.particles)
    for dt, u, rows in steps:
        same_draws(pc, pn, scheme)
        oc, on = pc.step(dt, u, rows), pn.step(dt, u, rows)
        assert (oc.updated, oc.resampled, oc.recovered) == (on.updated, on.resampled, on.recovered)
        np.testing.assert_allclose(oc.mean, on.mean, rtol=1e-9, atol=1e-9)
        assert oc.cov is not None and on.cov is not None
        np.testing.assert_allclose(oc.cov, on.cov, rtol=1e-7, atol=1e-10)
        assert oc.ess == pytest.approx(on.ess, rel=1e-9)
        if on.updated:
            assert oc.log_likelihood == pytest.approx(on.log_likelihood, abs=1e-7)
        else:
            assert np.isnan(oc.log_likelihood)
        np.testing.assert_allclose(pc.particles, pn.particles, rtol=1e-10, atol=1e-10)
        pb_c, pb_n = pc.belief()[1], pn.belief()[1]
        np.testing.assert_allclose(pb_c, pb_n, rtol=1e-8, atol=1e-8)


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
    assert isinstance(pc, CompiledParticleFilter) and isinstance(pn, ParticleFilter)
    compare_pair(pc, pn, steps_of(ep, k), scheme, BOX_PRIOR)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_identical_to_numpy_with_the_same_draws(scheme: str, short_episode: Episode) -> None:
    # 5000 particles: three chunks, the last one partial.
    compare_steps(short_episode, 5000, scheme, "max_weight", None)


@pytest.mark.parametrize("extractor", ["mean", "max_weight"])
def test_identical_with_threshold_and_extractors(extractor: str, short_episode: Episode) -> None:
    compare_steps(short_episode, 3000, "systematic", extractor, 0.5, k=8)


def test_identical_on_the_parallel_kernels(short_episode: Episode) -> None:
    # max_weight: the parallel episode the thread tests below compile too. The extractors run
    # in the step's serial finish in both variants (estimators.compiled.step.episode), so the
    # weighted mean is checked by the serial tests above with the same code.
    compare_steps(short_episode, engine.PARALLEL_MIN + 1000, "stratified", "max_weight", None, k=3)


def test_building_blocks_match_numpy() -> None:
    rng = np.random.default_rng(1)
    for lw in (
        rng.normal(size=50) * 300.0,
        np.array([-1e4, -1e4 + np.log(3.0), -np.inf]),
        np.array([-np.inf, np.nan, -np.inf]),
    ):
        assert rk.log_sum_exp(lw) == pytest.approx(log_sum_exp(lw), rel=1e-12)
        wk, lk = rk.normalize(lw)
        wn, ln = normalize(lw)
        np.testing.assert_allclose(wk, wn, rtol=1e-12, atol=1e-300)
        assert lk == pytest.approx(ln, rel=1e-12)
        assert rk.ess(wk) == pytest.approx(ess(wn), rel=1e-12)
    w = rng.dirichlet(np.ones(40))
    u = rng.random(40)
    out = np.empty(40, dtype=np.int64)
    rk.inverse_cdf(rk.cumulative(w), u, out)
    np.testing.assert_array_equal(out, resampling._inverse_cdf(u, w))
    rk.systematic_from(rk.cumulative(w), 0.3, 40, out)
    np.testing.assert_array_equal(out, resampling._inverse_cdf((np.arange(40) + 0.3) / 40, w))
    # Hand-computed: weights (0.1, 0.25, 0.65), 4 samples at (j + 0.5)/4 = .125 .375 .625 .875.
    out4 = np.empty(4, dtype=np.int64)
    rk.systematic_from(rk.cumulative(np.array([0.1, 0.25, 0.65])), 0.5, 4, out4)
    assert out4.tolist() == [1, 2, 2, 2]
    det, rest, res = rk.residual_counts(np.array([0.1, 0.25, 0.65]), 4)
    assert det.tolist() == [1, 2, 2] and rest == 1
    np.testing.assert_allclose(res, np.array([0.4, 0.0, 0.6]) / 1.0)


def test_random_streams_are_uniform_and_normal() -> None:
    """KS tests of the kernel's own generator (xoshiro256+ and the ziggurat), fixed seed."""
    streams = rs.new_streams(np.random.default_rng(8), 1)
    U = np.empty((1, 200_000))
    Z = np.empty((2, 200_000))
    rs.draw_chunk(streams[0], 200_000, U, Z)
    u, z = U[0], Z.reshape(-1)
    assert stats.kstest(u, "uniform").pvalue > 1e-3
    assert stats.kstest(z, "norm").pvalue > 1e-3
    assert abs(z.mean()) < 5 / np.sqrt(4e5) and abs(z.var() - 1) < 5 * np.sqrt(2 / 4e5)
    # Tails beyond the ziggurat's base strip (r = 3.44) exist with the right frequency.
    tail = np.mean(np.abs(z) > 3.5)
    p = 2 * stats.norm.sf(3.5)
    assert abs(tail - p) < 5 * np.sqrt(p / 4e5)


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
    n = engine.PARALLEL_MIN + 3000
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
    monkeypatch.setattr(engine, "PARALLEL_MIN", 10**9)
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


class CountingCompiledPF(CompiledParticleFilter):
    calls: int = 0

    def _after_degenerate(self) -> None:
        self.calls += 1


@pytest.mark.parametrize("compiled", [True, False])
def test_degenerate_weights_recovered_on_both_paths(compiled: bool, short_episode: Episode) -> None:
    # sigma so small that sigma^2 underflows: every log-likelihood is NaN, every update dropped.
    cls = CountingCompiledPF if compiled else CountingPF
    pf = cls(
        motion=SeedMotion(mean_speed=0.4),
        measurement=SeedPylonMeasurement(sigma=1e-200),
        num_particles=300,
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


def test_the_factory_asks_the_parts() -> None:
    class ReSampled(SeedMotion):
        def sample(self, states: Any, control: Any, dt: float, rng: Any) -> Any:
            return super().sample(states, control, dt, rng)

    class SameMaths(SeedMotion):
        pass

    # A subclass that changes sample() has no kernel; one that does not keeps it.
    auto = make_particle_filter(
        motion=ReSampled(mean_speed=0.4), measurement=SeedPylonMeasurement(), num_particles=10
    )
    assert isinstance(auto, ParticleFilter) and not auto.uses_compiled
    kept = make_particle_filter(
        motion=SameMaths(mean_speed=0.4), measurement=SeedPylonMeasurement(), num_particles=10
    )
    assert isinstance(kept, CompiledParticleFilter) and kept.uses_compiled
    assert make_pf(10, "auto").uses_compiled
    assert make_pf(10, True).uses_compiled
    assert not make_pf(10, False).uses_compiled
    with pytest.raises(
        EstimationError, match=r"^compiled=true: no compiled kernel for the motion model ReSampled$"
    ):
        make_particle_filter(
            motion=ReSampled(mean_speed=0.4),
            measurement=SeedPylonMeasurement(),
            num_particles=10,
            compiled=True,
        )
    with pytest.raises(EstimationError, match="extractor '<lambda>'"):
        make_pf(10, True, extractor=lambda p, w, s: p[0])
    with pytest.raises(EstimationError, match="compiled must be"):
        make_pf(10, "yes")
    with pytest.raises(EstimationError, match="ParticleFilter is the numpy path"):
        ParticleFilter(
            motion=SeedMotion(mean_speed=0.4),
            measurement=SeedPylonMeasurement(),
            num_particles=10,
            compiled=True,
        )


def test_config_switch(short_episode: Episode) -> None:
    from eval import wiring
    from tests.test_particle_filter import seed_cfg

    for value, expect in (("auto", True), (True, True), (False, False)):
        cfg = seed_cfg(50, estimator={"name": "pf", "compiled": value})
        pf = wiring.build_estimator(cfg, short_episode)
        assert pf.uses_compiled is expect  # type: ignore[attr-defined]
        assert isinstance(pf, CompiledParticleFilter if expect else ParticleFilter)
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


def test_prepare_compiles_only_what_the_filter_runs() -> None:
    """prepare() compiles (or loads) this filter's specialisation; afterwards it is ready and
    nothing is left to compile; the numpy path has nothing to prepare."""
    pf = make_pf(64, True)
    assert isinstance(pf, CompiledParticleFilter) and pf.variant == "serial"
    assert pf.prepare() >= 0.0
    assert not pf.will_compile
    numpy_only = make_pf(64, "auto", extractor=ex.make("subtractive_exact"))
    assert isinstance(numpy_only, ParticleFilter)
    assert numpy_only.prepare() == 0.0 and not numpy_only.will_compile


@pytest.mark.parametrize("n", [1, 5, rs.CHUNK, 2 * rs.CHUNK + 37])
def test_multinomial_tables_by_chunk_match_the_serial_table(n: int) -> None:
    """The chunked global cumulative weight and bucket table (run in parallel in the
    parallel engine) equal the serial global_cumulative and bucket_table, with runs of zero
    weights across chunk edges."""
    from models.kernels.vmath import KERNEL_FASTMATH

    rng = np.random.default_rng(5)
    w = rng.random(n) * (rng.random(n) < 0.3)
    w[0 if n == 1 else n // 2] = 1.0
    chunks = (n + rs.CHUNK - 1) // rs.CHUNK
    lc = np.empty(n)
    offs, fac = np.empty(chunks), rng.uniform(0.5, 2.0, chunks)
    total = 0.0
    for c in range(chunks):
        part = w[c * rs.CHUNK : (c + 1) * rs.CHUNK] / fac[c]
        lc[c * rs.CHUNK : (c + 1) * rs.CHUNK] = part
        offs[c] = total
        total += fac[c] * np.cumsum(part)[-1]
    want, want_tab = lc.copy(), np.empty(n, dtype=np.int64)
    rk.global_cumulative(want, offs, fac, 1.0 / total, n)
    rk.bucket_table(want, n, want_tab)
    got, got_tab = lc.copy(), np.empty(n, dtype=np.int64)
    tables = numba.njit(fastmath=KERNEL_FASTMATH, error_model="numpy")(rk.multinomial_tables)
    tables(got, offs, fac, 1.0 / total, got_tab)  # the engine's flags (step._variant)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(got_tab, want_tab)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.sampled_from([0.0, 0.0, 1e-300, 1e-9, 0.5, 1.0, 3.0]), min_size=1, max_size=60),
    st.lists(st.floats(min_value=0.0, max_value=1.0, exclude_max=True), min_size=1, max_size=40),
)
def test_bucket_search_is_searchsorted(weights: list[float], draws: list[float]) -> None:
    """The multinomial bucket table gives exactly the binary search's ancestors (zero weights:
    repeated cumulative values, so buckets of four or more particles; draws on and just below
    bucket edges included)."""
    w = np.array(weights)
    if w.sum() == 0:
        w[-1] = 1.0
    n = len(w)
    lc = np.cumsum(w)  # one chunk: the local cumulative is the global one before scaling
    offs, fac = np.zeros(1), np.ones(1)
    tab = np.empty(n, dtype=np.int64)
    g = w.copy()
    rk.global_cumulative(g, offs, fac, 1.0 / lc[-1], n)
    rk.bucket_table(g, n, tab)
    ref_cum = lc * (1.0 / lc[-1])  # the kernels scale by the inverse total
    ref_cum[-1] = 1.0
    np.testing.assert_array_equal(g, ref_cum)
    # The table: each bucket's first particle, counted (the last particle never counts).
    buckets = np.floor(ref_cum[:-1] * n)
    np.testing.assert_array_equal(tab, [np.count_nonzero(buckets < b) for b in range(n)])
    edges = [b / n for b in range(n)] + [np.nextafter(b / n, 0.0) for b in range(1, n)]
    for u in list(draws) + edges:
        want = min(int(np.searchsorted(ref_cum, u, side="right")), n - 1)
        assert rk.bucket_search(g, tab, n, u) == want
