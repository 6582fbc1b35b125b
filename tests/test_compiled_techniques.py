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
from estimators.regularisation import Regularisation
from estimators.run import FilterResult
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


def jitter_draws(pc: Any, pn: Any, scheme: str) -> None:
    from estimators.compiled import dispatch

    assert pc._state is not None
    nu, nz = dispatch.draws_per_particle(pc._plan.motion)
    pn._rng = JitterStreamRng(pc._state.streams.copy(), pc.num_particles, scheme, nu, nz)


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
