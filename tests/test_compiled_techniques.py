"""The PF's robustness techniques on the compiled path: identical to the numpy path when fed the
same draws, doing what they are for, and reproducible per seed whatever the number of threads."""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
import pytest

from datasets.types import Episode
from estimators import ParticleFilter, Prior, resampling, run_filter
from estimators import extraction as ex
from estimators.compiled import make_particle_filter
from estimators.compiled import step as engine
from estimators.compiled import streams as rs
from estimators.compiled.filter import CompiledParticleFilter
from estimators.kld import KLDSampling
from estimators.regularisation import Regularisation
from estimators.resetting import Resetting
from estimators.run import FilterResult
from estimators.tempering import Tempering
from eval.runner import make_rng
from models.errors import EstimationError
from models.measurement import LidarFrameMeasurement
from models.motion import SpeedStateMotion
from tests.test_compiled import BOX_PRIOR, StreamRng, assert_same, compare_pair, make_pf, steps_of


class JitterStreamRng(StreamRng):
    """:class:`tests.test_compiled.StreamRng` that also hands out regularisation's normals: a
    ``(n, k)`` request once the predict normals are used up gets the ``k`` normals per particle
    each chunk's stream draws next (after the resampler's draws), as the engine's jitter does."""

    def standard_normal(self, size: int | tuple[int, int]) -> np.ndarray:
        if self.iz < self.Z.shape[0]:
            return super().standard_normal(size)
        assert isinstance(size, tuple) and size[0] == self.n
        _, e = rs.draws(self.streams, self.n, 0, size[1])
        return np.asarray(e.T.copy())


class KldStreamRng(JitterStreamRng):
    """KLD-sampling's ``rng.random(max_particles)``: the uniforms the kernel draws one by one
    from the resampling stream (whatever the count)."""

    def random(self, size: int | None = None) -> Any:
        st = self.streams[self.n_chunks]
        if size is None:
            return rs.next_uniform(st)
        return np.array([rs.next_uniform(st) for _ in range(size)])


def jitter_draws(pc: Any, pn: Any, scheme: str) -> None:
    from estimators.compiled import dispatch

    assert pc._state is not None
    nu, nz = dispatch.draws_per_particle(pc._plan.motion)
    pn._rng = JitterStreamRng(pc._state.streams.copy(), len(pc.particles), scheme, nu, nz)


@pytest.mark.parametrize(
    ("scheme", "n", "reg"),
    [
        ("multinomial", 5000, Regularisation()),
        ("systematic", 3000, Regularisation(scale=0.8, dims=(0, 2))),
        ("stratified", 2500, Regularisation(scale=1.5, dims=(1,))),
        ("residual", 2100, Regularisation(scale=0.5)),
    ],
)
def test_regularisation_identical_to_numpy_with_the_same_draws(
    scheme: str, n: int, reg: Regularisation, short_episode: Episode, monkeypatch: Any
) -> None:
    """Every output of every step (the reported covariance is the regularised density's) and
    the roughened particles agree with the numpy path's to round-off."""
    kw = {"resampler": resampling.get(scheme), "extractor": ex.mean, "regularisation": reg}
    pc, pn = make_pf(n, True, **kw), make_pf(n, False, **kw)
    assert isinstance(pc, CompiledParticleFilter) and isinstance(pn, ParticleFilter)
    monkeypatch.setattr("tests.test_compiled.same_draws", jitter_draws)
    compare_pair(pc, pn, steps_of(short_episode, 6), scheme, BOX_PRIOR)


def test_regularisation_moves_the_survivors_by_the_kernel(short_episode: Episode) -> None:
    """After one resampling step the compiled cloud has no two equal particles (without the
    kernel, resampling 5000 particles from a 0.1 m likelihood leaves many copies), and the
    reported covariance is ``(1 + h^2)`` times the one without regularisation."""
    dt, u, rows = steps_of(short_episode, 1)[0]
    reg = Regularisation()
    outs, clouds = [], []
    for r in (None, reg):
        pf = make_pf(5000, True, regularisation=r, extractor=ex.mean)
        pf.reset(BOX_PRIOR, np.random.default_rng(3))
        outs.append(pf.step(dt, u, rows))
        clouds.append(pf.particles)
    assert len(np.unique(clouds[0][:, 0])) < 2500
    assert len(np.unique(clouds[1][:, 0])) == 5000
    h = reg.bandwidth(5000, 3)
    np.testing.assert_allclose(outs[1].cov, (1 + h * h) * outs[0].cov, rtol=1e-12)


def _sharp(compiled: bool, regularise: bool) -> Any:
    motion = SpeedStateMotion(sigma_speed=0.0, sigma_yaw=0.0, sigma_pos=0.0)
    meas = LidarFrameMeasurement(landmark=(0.0, 5.0), sigma=0.01, state_space=motion.state_space)
    return make_particle_filter(
        motion=motion,
        measurement=meas,
        num_particles=500,
        compiled=compiled,
        regularisation=Regularisation() if regularise else None,
        extractor=ex.mean,
    )


@pytest.mark.parametrize("regularise", [False, True])
def test_compiled_sharp_likelihood_collapses_only_without_regularisation(regularise: bool) -> None:
    """As tests/test_regularisation.py on the compiled path: no process noise, a 1 cm lidar, a
    1 m prior; without roughening the cloud is a handful of distinct particles after 30
    readings, with it every particle is distinct and the mean within 3 cm of the truth."""
    pf = _sharp(True, regularise)
    assert isinstance(pf, CompiledParticleFilter)
    rng = np.random.default_rng(7)
    pf.reset(Prior(kind="unknown", pose=np.zeros(3), box=(-1.0, 1.0, -1.0, 1.0)), rng)
    truth = np.array([[0.2, -0.1, 0.0, 0.0]])
    for _ in range(30):
        z = pf.measurement.predict(truth, None)[0] + 0.01 * rng.standard_normal(2)
        out = pf.step(0.1, np.zeros(3), z[None, :])
    distinct = len(np.unique(pf.particles[:, 0]))
    if regularise:
        assert distinct == pf.num_particles
        assert np.hypot(*(out.mean[:2] - truth[0, :2])) < 0.03
        assert out.cov is not None and 0.0 < np.sqrt(out.cov[0, 0]) < 0.05
    else:
        assert distinct < 20


def run(ep: Episode, n: int, seed: int, whole: bool = True, steps: int = 120, **kw: Any) -> Any:
    pf = make_pf(n, True, **kw)
    return run_filter(
        pf,
        t=ep.t[:steps],
        dt=ep.dt[:steps],
        controls=ep.controls[:steps],
        measurements=ep.measurements[:steps],
        prior=BOX_PRIOR,
        rng=make_rng(seed),
        snapshot_every=40,
        whole_episode=whole,
    )


def test_regularised_run_is_the_same_whole_or_step_by_step(short_episode: Episode) -> None:
    """The jitter draws do not depend on where a compiled call ends."""
    reg = Regularisation(scale=0.8)
    a = run(short_episode, 700, 3, whole=True, regularisation=reg)
    b = run(short_episode, 700, 3, whole=False, regularisation=reg)
    assert_same(a, b)


def test_regularised_run_same_seed_same_run_whatever_the_threads(
    short_episode: Episode, monkeypatch: pytest.MonkeyPatch
) -> None:
    n = engine.PARALLEL_MIN + 3000
    reg = Regularisation()
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one: FilterResult = run(short_episode, n, 5, steps=40, regularisation=reg)
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = run(short_episode, n, 5, steps=40, regularisation=reg)
    finally:
        numba.set_num_threads(before)
    assert_same(one, many)
    monkeypatch.setattr(engine, "PARALLEL_MIN", 10**9)
    assert_same(run(short_episode, n, 5, steps=40, regularisation=reg), one)
    other = run(short_episode, n, 6, steps=40, regularisation=reg)
    assert not np.array_equal(other.means, one.means)


def test_factory_compiles_regularisation_but_not_its_shrinkage() -> None:
    kw: dict[str, Any] = {"regularisation": Regularisation(scale=0.8)}
    assert isinstance(make_pf(100, "auto", **kw), CompiledParticleFilter)
    shrink = {"regularisation": Regularisation(shrink=True)}
    assert isinstance(make_pf(100, "auto", **shrink), ParticleFilter)
    with pytest.raises(EstimationError, match="regularisation"):
        make_pf(100, True, **shrink)
    with pytest.raises(EstimationError, match="outside"):
        make_pf(100, True, regularisation=Regularisation(dims=(5,)))


# -- resetting: the initialisation from the first measurement ---------------------------------


def both_draws(pc: Any, pn: Any, scheme: str) -> None:
    """The compiled step's draws to the numpy filter, and the same draws to the compiled
    filter's own generator (which the step on the numpy path's code uses)."""
    jitter_draws(pc, pn, scheme)
    from estimators.compiled import dispatch

    nu, nz = dispatch.draws_per_particle(pc._plan.motion)
    pc._rng = JitterStreamRng(pc._state.streams.copy(), len(pc.particles), scheme, nu, nz)


@pytest.mark.parametrize("reg", [None, Regularisation(scale=0.8)])
def test_initialisation_identical_to_numpy_with_the_same_draws(
    reg: Regularisation | None, short_episode: Episode, monkeypatch: Any
) -> None:
    """Unknown start, every particle drawn from the first reading (a step run on the numpy
    path's code), then compiled steps: every output and the particles agree with the numpy
    path's fed the same draws. The first step has no reading, so the initialisation happens
    at the second."""
    kw = {"resampler": resampling.systematic, "extractor": ex.mean, "regularisation": reg}
    # One Resetting each: it holds the pending initialisation.
    pc = make_pf(3000, True, resetting=Resetting(init_fraction=1.0), start="unknown", **kw)
    pn = make_pf(3000, False, resetting=Resetting(init_fraction=1.0), **kw)
    assert isinstance(pc, CompiledParticleFilter) and isinstance(pn, ParticleFilter)
    steps = steps_of(short_episode, 6)
    steps[0] = (steps[0][0], steps[0][1], steps[0][2][:0])
    monkeypatch.setattr("tests.test_compiled.same_draws", both_draws)
    compare_pair(pc, pn, steps, "systematic", BOX_PRIOR)
    assert pc.resetting is not None and not pc.resetting._pending_init


def test_initialisation_finds_the_robot_from_an_unknown_start(short_episode: Episode) -> None:
    """A 1 cm pylon likelihood, 1000 particles spread over a 12 m box: without the
    initialisation the first update puts the weight on the particles that happen to be
    nearest the reading's position (a few tenths of a metre off); with it every particle is
    drawn from the reading. Position error at the first reading on the compiled path, seeds
    0-7: measured mean 0.048 m (max 0.075) with it, 0.176 m without."""
    ep = short_episode
    assert ep.truth is not None

    def error(init: bool, seed: int) -> float:
        pf = make_pf(
            1000,
            True,
            sigma=0.01,
            extractor=ex.mean,
            resetting=Resetting(init_fraction=1.0) if init else None,
            start="unknown",
        )
        assert isinstance(pf, CompiledParticleFilter)
        fr = run_filter(
            pf,
            t=ep.t[:3],
            dt=ep.dt[:3],
            controls=ep.controls[:3],
            measurements=ep.measurements[:3],
            prior=BOX_PRIOR,
            rng=make_rng(seed),
            snapshot_every=0,
        )
        return float(np.hypot(*(fr.means[1, :2] - np.asarray(ep.truth)[1, :2])))

    with_init = np.array([error(True, s) for s in range(8)])
    without = np.array([error(False, s) for s in range(8)])
    assert with_init.mean() < 0.08 and with_init.max() < 0.1, with_init
    assert without.mean() > 2 * with_init.mean(), (with_init, without)


def test_initialising_run_is_reproducible_and_split_independent(short_episode: Episode) -> None:
    kw = {"resetting": Resetting(init_fraction=1.0), "start": "unknown", "extractor": ex.mean}
    a = run(short_episode, 700, 3, whole=True, **kw)
    b = run(short_episode, 700, 3, whole=False, **kw)
    c = run(short_episode, 700, 3, whole=True, **kw)
    assert_same(a, b)
    assert_same(a, c)


def test_factory_compiles_resetting_where_the_kernel_can_invert() -> None:
    """The initialisation with any model; the per-update resets with the pylon models (their
    kernel inverts the reading), not with range-bearing (numpy path, or a clear error)."""
    from models.odometry import UnicycleOdometry
    from models.range_bearing import RangeBearingMeasurement

    init = {"resetting": Resetting(init_fraction=1.0), "start": "unknown"}
    assert isinstance(make_pf(100, "auto", **init), CompiledParticleFilter)
    resets = {"resetting": Resetting(reset=True), "start": "unknown"}
    assert isinstance(make_pf(100, "auto", **resets), CompiledParticleFilter)
    rb = {
        "motion": UnicycleOdometry(),
        "measurement": RangeBearingMeasurement(landmarks=((4.0, 0.0), (0.0, 5.0))),
        "num_particles": 100,
        "resetting": Resetting(reset=True),
    }
    assert isinstance(make_particle_filter(compiled="auto", **rb), ParticleFilter)
    with pytest.raises(EstimationError, match=r"pf\.resetting\.reset"):
        make_particle_filter(compiled=True, **rb)
    init_rb = {**rb, "resetting": Resetting(init_fraction=1.0)}
    assert isinstance(make_particle_filter(compiled="auto", **init_rb), CompiledParticleFilter)


# -- resetting: the per-update resets ---------------------------------------------------------

TRUTH = np.array([[1.0, -1.0, 0.2, 0.0]])


def _lidar_pf(resetting: Resetting, compiled: bool | str = True, n: int = 500) -> Any:
    motion = SpeedStateMotion(sigma_speed=0.1, sigma_pos=0.01)
    meas = LidarFrameMeasurement(landmark=(0.0, 5.0), sigma=0.02, state_space=motion.state_space)
    return make_particle_filter(
        motion=motion, measurement=meas, num_particles=n, compiled=compiled, resetting=resetting
    )


@pytest.mark.parametrize("offset", [0.0, 1.0])
def test_compiled_reset_fires_only_on_an_inconsistent_cloud(offset: float) -> None:
    """As tests/test_resetting.py on the compiled path: a cloud at the truth (2 cm spread)
    never resets in 50 readings; the same cloud 1 m off resets at the first reading, and
    afterwards the estimate is back within 10 cm."""
    pf = _lidar_pf(Resetting(reset=True, reset_fraction=0.1, threshold=20.0))
    assert isinstance(pf, CompiledParticleFilter)
    rng = np.random.default_rng(3)
    pf.reset(Prior(kind="known", pose=TRUTH[0, :3]), rng)
    pf.set_belief(
        TRUTH + np.array([offset, 0, 0, 0]) + 0.02 * rng.standard_normal((500, 4)) * [1, 1, 0, 0],
        np.zeros(500),
    )
    flags = []
    for _ in range(50):
        z = pf.measurement.predict(TRUTH, None) + 0.02 * rng.standard_normal((1, 2))
        out = pf.step(0.0, np.array([0.2, 0, 0]), z)
        flags.append(out.recovered)
    if offset == 0.0:
        assert not any(flags)
    else:
        assert flags[0]
        assert np.hypot(*(out.mean[:2] - TRUTH[0, :2])) < 0.1


def test_reset_trigger_is_the_numpy_averaged_trigger() -> None:
    """The kernel's trigger fed the same gaps as :class:`Resetting` (per-step threshold, the
    averaged trigger with its plain-mean start and restarts) gives the same decisions and
    averages at every reading."""
    from estimators.compiled import techniques

    rng = np.random.default_rng(5)
    gaps = np.concatenate(
        [2 + rng.standard_normal(120), 8 + rng.standard_normal(30), [np.nan, 45.0, -np.inf]]
    )
    gaps = np.concatenate([gaps, 2 + rng.standard_normal(60)])
    rst = Resetting(reset=True, threshold=40.0, average_drop=3.0, alpha_fast=0.2)
    rst.start(False)
    avg = np.array([np.nan, np.nan, 0.0])
    fired = []
    for g in gaps:
        if g > rst.threshold:
            numpy_fires = True
            rst._fast = rst._slow
        else:
            numpy_fires = rst._drifting(float(g))
        kernel_fires = techniques.reset_trigger(float(g), 40.0, 3.0, 0.2, 0.01, avg)
        assert kernel_fires == numpy_fires
        np.testing.assert_allclose(avg[:2], [rst._fast, rst._slow], rtol=1e-12, equal_nan=True)
        assert avg[2] == rst._count
        fired.append(kernel_fires)
    assert any(fired[120:150]) and fired[151] and not any(fired[:120])


def test_pylon_invert_kernel_is_the_models_invert() -> None:
    """The invert kernel fed the same normals as the models' ``invert`` (both pylon models)."""
    from estimators.compiled import step as engine
    from models.kernels import seed
    from models.measurement import SeedPylonMeasurement

    rng = np.random.default_rng(2)
    states = np.column_stack([rng.normal(size=(50, 2)), rng.uniform(-3, 3, 50), np.ones(50)])
    row = np.array([0.3, 5.2])
    motion = SpeedStateMotion()
    for model in (
        LidarFrameMeasurement(landmark=(0.0, 5.0), sigma=0.02, state_space=motion.state_space),
        SeedPylonMeasurement(landmark=(1.0, 4.0), sigma=0.05, state_space=motion.state_space),
    ):
        e = rng.standard_normal((50, 2))

        class Fixed:
            def __init__(self, normals: np.ndarray) -> None:
                self.normals = normals

            def standard_normal(self, size: tuple[int, int]) -> np.ndarray:
                return self.normals

        want = model.invert(row[None, :], states, Fixed(e))  # type: ignore[arg-type]
        geo = engine.geometry(4, (0, 1, 2), (2,))
        t = np.vstack([states.T, np.cos(states[:, 2]), np.sin(states[:, 2])])
        rec = model.measurement_kernel().model
        for j in range(50):
            seed.pylon_invert(rec, row, t, j, e[j, 0], e[j, 1])
        np.testing.assert_allclose(t[: geo.d].T, want, rtol=1e-12, atol=1e-12)


def test_compiled_resets_recover_a_kidnapped_robot() -> None:
    """The speed_lidar preset's PF without the proposal (which has no kernel) on the compiled
    path, kidnapped by 3 m at step 600 of a simulated run: back under 0.2 m within 10 steps on
    3 seeds (measured: at most 0.16 m over steps 610-700), its ATE before the kidnap that of a
    normal run (measured 0.07-0.08 m)."""
    from eval import metrics
    from eval.robustness import run_metrics

    for seed in range(3):
        m = run_metrics(
            [
                "experiment=speed_lidar",
                "estimator=pf",
                "pf.proposal.enabled=false",
                "estimator.compiled=true",
                "dataset=sim",
                "dataset.kidnap_step=600",
                "dataset.kidnap_offset=[3.0,0.0]",
                f"seed={seed}",
            ],
            keep_steps=True,
        )
        err = m["_steps"]["ate_error"].to_numpy()
        assert metrics.rmse(err[:600]) < 0.15
        assert np.all(err[610:700] < 0.2)
        assert m["recoveries"] >= 1


def test_resetting_run_same_seed_same_run_whatever_the_threads_or_calls(
    short_episode: Episode, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A 1 cm likelihood from an unknown start with resets on (a 3-nat threshold, so they
    fire): the same run with 1 or all threads, serial or parallel kernels, whole episode or
    step by step."""
    n = engine.PARALLEL_MIN + 3000

    def go(whole: bool = True, seed: int = 5) -> FilterResult:
        return run(  # type: ignore[no-any-return]
            short_episode,
            n,
            seed,
            whole=whole,
            steps=30,
            sigma=0.01,
            resetting=Resetting(reset=True, threshold=3.0, average_drop=3.0),
            regularisation=Regularisation(),
        )

    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = go()
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = go()
    finally:
        numba.set_num_threads(before)
    assert one.recovered.sum() >= 1
    assert_same(one, many)
    assert_same(go(whole=False), one)
    monkeypatch.setattr(engine, "PARALLEL_MIN", 10**9)
    assert_same(go(), one)
    assert not np.array_equal(go(seed=6).means, one.means)


# -- KLD-sampling -----------------------------------------------------------------------------


@pytest.mark.parametrize("start", ["known", "unknown"])
def test_kld_identical_to_numpy_with_the_same_draws(
    start: str, short_episode: Episode, monkeypatch: Any
) -> None:
    """KLD-sampling's ancestors, counts and every output agree with the numpy path's fed the
    same uniforms (the kernel draws them from the resampling stream, as the numpy path's
    ``rng.random`` is given them here); an unknown start begins with ``max_particles``."""
    kld = KLDSampling(min_particles=300, max_particles=4000, bin_size=(0.2, 0.2, 0.2))
    kw = {"resampler": resampling.systematic, "extractor": ex.mean, "kld": kld}
    pc, pn = make_pf(3000, True, **kw), make_pf(3000, False, **kw)
    assert isinstance(pc, CompiledParticleFilter) and isinstance(pn, ParticleFilter)
    prior = BOX_PRIOR if start == "unknown" else Prior(kind="known", pose=BOX_PRIOR.pose)
    counts = []

    def step_counts(pc: Any, pn: Any, scheme: str) -> None:
        from estimators.compiled import dispatch

        counts.append(len(pc.particles))
        assert len(pc.particles) == len(pn.particles)
        nu, nz = dispatch.draws_per_particle(pc._plan.motion)
        pn._rng = KldStreamRng(pc._state.streams.copy(), len(pc.particles), scheme, nu, nz)

    monkeypatch.setattr("tests.test_compiled.same_draws", step_counts)
    compare_pair(pc, pn, steps_of(short_episode, 6), "systematic", prior)
    assert counts[0] == (4000 if start == "unknown" else 3000)
    assert len(set(counts)) > 1  # the count adapts


def test_kld_count_follows_the_spread_of_the_belief(short_episode: Episode) -> None:
    """From an unknown start the compiled filter begins with max_particles (8000); with 2 cm
    bins the count rises while the belief is spread along the reading's arc and falls as it
    converges (measured, seed 2: up to 2450 over steps 0-11, mean 509 over steps 20-59); the
    counts are the run's particle_count."""
    kld = KLDSampling(min_particles=100, max_particles=8000, bin_size=(0.02, 0.02, 0.02))
    pf = make_pf(1000, True, kld=kld)
    pf.reset(BOX_PRIOR, np.random.default_rng(0))
    assert len(pf.particles) == 8000
    fr = run(short_episode, 1000, 2, steps=60, kld=kld, extractor=ex.mean)
    assert fr.particle_count is not None
    assert np.all((fr.particle_count >= 100) & (fr.particle_count <= 8000))
    assert fr.particle_count[:12].max() > 1500
    assert fr.particle_count[20:].mean() < 1000


def test_kld_run_same_seed_same_run_whatever_the_threads_or_calls(
    short_episode: Episode, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Fine bins: the count varies above the parallel kernels' threshold.
    kld = KLDSampling(
        min_particles=engine.PARALLEL_MIN + 100, max_particles=40_000, bin_size=(0.003,) * 3
    )

    def go(whole: bool = True, seed: int = 5) -> FilterResult:
        return run(  # type: ignore[no-any-return]
            short_episode, 20_000, seed, whole=whole, steps=25, kld=kld,
            regularisation=Regularisation(),
        )  # fmt: skip

    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = go()
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = go()
    finally:
        numba.set_num_threads(before)
    assert one.particle_count is not None and len(set(one.particle_count.tolist())) > 1
    assert_same(one, many)
    np.testing.assert_array_equal(one.particle_count, many.particle_count)  # type: ignore[arg-type]
    assert_same(go(whole=False), one)
    monkeypatch.setattr(engine, "PARALLEL_MIN", 10**9)
    assert_same(go(), one)


def test_compiled_resets_statistically_equal_to_numpy() -> None:
    """A cloud 1 m off the truth, 30 readings, per-step and averaged triggers: on both paths
    exactly one reset (at the first reading) on each of 12 seeds, and the mean position
    error over the readings agrees within 4 standard errors (measured: 0.053 +- 0.014 m
    compiled, 0.048 +- 0.013 m numpy)."""

    def go(compiled: bool, seed: int) -> tuple[int, float]:
        pf = _lidar_pf(Resetting(reset=True, threshold=20.0, average_drop=3.0), compiled)
        rng = np.random.default_rng(seed)
        pf.reset(Prior(kind="known", pose=TRUTH[0, :3]), rng)
        offset = TRUTH + np.array([1.0, 0, 0, 0])
        pf.set_belief(offset + 0.02 * rng.standard_normal((500, 4)) * [1, 1, 0, 0], np.zeros(500))
        resets, errors = 0, []
        for _ in range(30):
            z = pf.measurement.predict(TRUTH, None) + 0.02 * rng.standard_normal((1, 2))
            out = pf.step(0.0, np.array([0.2, 0, 0]), z)
            resets += int(out.recovered)
            errors.append(float(np.hypot(*(out.mean[:2] - TRUTH[0, :2]))))
        return resets, float(np.mean(errors))

    c = np.array([go(True, s) for s in range(12)])
    n = np.array([go(False, s) for s in range(100, 112)])
    assert np.all(c[:, 0] == 1) and np.all(n[:, 0] == 1)
    se = np.sqrt(c[:, 1].var(ddof=1) / 12 + n[:, 1].var(ddof=1) / 12)
    assert abs(c[:, 1].mean() - n[:, 1].mean()) < 4 * se, (c, n)


# -- tempering ----------------------------------------------------------------------------------


def tempering_draws(pc: Any, pn: Any, scheme: str) -> None:
    """As :func:`both_draws`, the compiled filter's generator past the predict draws (the
    kernel made them): a tempered update on the numpy path's code then draws what the numpy
    filter's does."""
    both_draws(pc, pn, scheme)
    pc._rng.iz = pc._rng.Z.shape[0]
    pc._rng.iu = pc._rng.U.shape[0]


@pytest.mark.parametrize("reg", [None, Regularisation(scale=0.8)])
def test_tempering_identical_to_numpy_with_the_same_draws(
    reg: Regularisation | None, short_episode: Episode, monkeypatch: Any
) -> None:
    """A spread cloud meets a 0.1 m likelihood: the kernel returns before each update that
    needs tempering and the stages run on the numpy path's code; fed the same draws every
    output and the particles agree with the numpy path's, and the first update is tempered
    (its ESS is above the one-stage update's)."""
    kw = {
        "resampler": resampling.systematic,
        "extractor": ex.mean,
        "regularisation": reg,
        "tempering": Tempering(ess_fraction=0.5),
    }
    pc, pn = make_pf(3000, True, **kw), make_pf(3000, False, **kw)
    assert isinstance(pc, CompiledParticleFilter) and isinstance(pn, ParticleFilter)
    monkeypatch.setattr("tests.test_compiled.same_draws", tempering_draws)
    compare_pair(pc, pn, steps_of(short_episode, 6), "systematic", BOX_PRIOR)
    dt, u, rows = steps_of(short_episode, 1)[0]
    plain = make_pf(3000, True, resampler=resampling.systematic)
    for pf in (plain, pc):
        pf.reset(BOX_PRIOR, np.random.default_rng(4))
    assert pc.step(dt, u, rows).ess > 5 * plain.step(dt, u, rows).ess


def test_factory_compiles_tempering() -> None:
    assert isinstance(make_pf(100, "auto", tempering=Tempering()), CompiledParticleFilter)


def test_tempered_run_same_seed_same_run_whatever_the_threads_or_calls(
    short_episode: Episode,
) -> None:
    n = engine.PARALLEL_MIN + 3000

    def go(whole: bool = True) -> FilterResult:
        return run(  # type: ignore[no-any-return]
            short_episode, n, 5, whole=whole, steps=15, tempering=Tempering()
        )

    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = go()
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = go()
    finally:
        numba.set_num_threads(before)
    assert_same(one, many)
    assert_same(go(whole=False), one)


@pytest.mark.parametrize(
    ("kw", "full"),
    [
        ({}, False),
        ({"regularisation": Regularisation()}, True),
        ({"resetting": Resetting(init_fraction=1.0, reset=False)}, False),
        ({"resetting": Resetting(init_fraction=1.0, reset=True)}, True),
        ({"kld": KLDSampling(min_particles=100, max_particles=1000)}, True),
        ({"tempering": Tempering()}, True),
    ],
)
def test_engine_compiles_technique_kernels_only_for_runs_that_use_them(
    kw: dict[str, Any], full: bool
) -> None:
    """A PF with none of the in-kernel techniques runs the plain engine, whose technique
    kernels are the no-ops of ``step._TECHNIQUES_OFF`` (so they are never compiled); any such
    technique selects the full engine (nothing is compiled here: the bindings are read)."""
    pf = make_pf(1000, True, **kw)
    assert isinstance(pf, CompiledParticleFilter)
    dispatcher = pf._episode(engine)
    bound = dispatcher.py_func.__globals__
    if full:
        assert bound["reset_probe"] is engine.reset_probe
        assert bound["reset_trigger"] is engine.reset_trigger
    else:
        for name, off in engine._TECHNIQUES_OFF.items():
            assert bound[name] is off, name
    finish = bound["FINISH"].py_func.__globals__
    assert (finish["kld_ancestors"] is engine.kld_ancestors) == full
    predict = bound["PREDICT_WEIGH"].py_func.__globals__
    assert (predict["jitter_chunk"] is engine.jitter_chunk) == full
