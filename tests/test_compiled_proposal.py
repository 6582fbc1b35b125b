"""The linearised optimal proposal on the compiled path: identical to the numpy path when fed
the same draws, the factory's choice of path, what it is for (an even weighting under a sharp
likelihood), and reproducible per seed whatever the number of threads."""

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
from estimators.compiled.filter import CompiledParticleFilter
from estimators.proposal import LinearisedProposal
from estimators.regularisation import Regularisation
from estimators.resetting import Resetting
from estimators.run import FilterResult
from eval.runner import make_rng
from models.errors import EstimationError
from models.measurement import LidarFrameMeasurement, SeedPylonMeasurement
from models.motion import ImuAccelMotion, SpeedStateMotion
from tests.test_compiled import assert_same, compare_pair, steps_of
from tests.test_compiled_techniques import jitter_draws

MOTION = SpeedStateMotion()


def _pf(n: int, compiled: bool | str, frame: bool = True, **kw: Any) -> Any:
    cls = LidarFrameMeasurement if frame else SeedPylonMeasurement
    return make_particle_filter(
        motion=MOTION,
        measurement=cls(sigma=0.02, state_space=MOTION.state_space),
        num_particles=n,
        compiled=compiled,
        extractor=ex.mean,
        proposal=LinearisedProposal(),
        **kw,
    )


def _prior(ep: Episode) -> Prior:
    return Prior(kind="known", pose=ep.scenario.start_pose[:3])


@pytest.mark.parametrize(
    ("frame", "scheme", "reg"),
    [(True, "systematic", Regularisation(scale=0.8)), (False, "multinomial", None)],
)
def test_proposal_identical_to_numpy_with_the_same_draws(
    frame: bool,
    scheme: str,
    reg: Regularisation | None,
    short_episode: Episode,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Both pylon models, fed the same draws: every output and the particles agree with the
    numpy path's to round-off (the forward-difference Jacobian divides the rounding of the
    residuals by ``fd_step``, hence 1e-10 rather than 1e-14), through steps with one row
    (the proposal), none (predict only), two rows (a 4-component residual) and ``dt = 0``
    (``Q`` singular: a bootstrap step on both paths)."""
    steps = steps_of(short_episode, 9)
    dt, u, rows = steps[5]
    steps[5] = (dt, u, np.vstack([rows, rows + 0.03]))
    dt, u, rows = steps[7]
    steps[7] = (0.0, u, rows)
    kw = {"resampler": resampling.get(scheme), "regularisation": reg}
    pc, pn = _pf(3000, True, frame, **kw), _pf(3000, False, frame, **kw)
    assert isinstance(pc, CompiledParticleFilter) and isinstance(pn, ParticleFilter)
    if reg is not None:
        monkeypatch.setattr("tests.test_compiled.same_draws", jitter_draws)
    compare_pair(pc, pn, steps, scheme, _prior(short_episode))


def test_factory_compiles_the_proposal_where_the_models_have_its_kernels() -> None:
    """The speed state with a pylon model: compiled, on the full engine (whose proposal
    kernels are the real ones); the IMU motion (noise through the yaw, no such kernels): the
    numpy path, and one error line with ``compiled=true``."""
    pf = _pf(100, "auto")
    assert isinstance(pf, CompiledParticleFilter)
    bound = pf._episode(engine).py_func.__globals__
    assert bound["step_noise"] is not engine._off_step_noise
    imu = ImuAccelMotion()
    kw = {
        "motion": imu,
        "measurement": SeedPylonMeasurement(state_space=imu.state_space),
        "num_particles": 100,
        "proposal": LinearisedProposal(),
    }
    assert isinstance(make_particle_filter(compiled="auto", **kw), ParticleFilter)
    with pytest.raises(EstimationError, match=r"pf\.proposal") as err:
        make_particle_filter(compiled=True, **kw)
    assert "\n" not in str(err.value)
    with pytest.raises(EstimationError, match="cannot be combined"):
        from estimators.tempering import Tempering

        _pf(100, True, tempering=Tempering())


def test_compiled_proposal_keeps_the_weights_even(short_episode: Episode) -> None:
    """A 2 cm lidar against the compass's 0.024 rad: the bootstrap PF's ESS collapses at each
    reading, the proposal's stays most of the cloud (measured, the first 100 steps of the short
    run, 1000 particles: median ESS 50 against 700), and its estimate is closer to the truth
    (position RMSE 1.02 m against 0.13 m)."""
    ep = short_episode
    out = {}
    for use in (False, True):
        pf = _pf(1000, True) if use else _bootstrap(1000)
        assert isinstance(pf, CompiledParticleFilter)
        fr = run_filter(
            pf,
            t=ep.t[:100],
            dt=ep.dt[:100],
            controls=ep.controls[:100],
            measurements=ep.measurements[:100],
            prior=_prior(ep),
            rng=make_rng(3),
            snapshot_every=0,
        )
        assert ep.truth is not None
        err = np.hypot(*(fr.means[:, :2] - ep.truth[:100, :2]).T)
        out[use] = (float(np.median(fr.ess[fr.updated])), float(np.sqrt(np.mean(err**2))))
    assert out[True][0] > 0.5 * 1000 and out[True][0] > 5 * out[False][0]
    assert out[True][1] < 0.2 and out[True][1] < 0.5 * out[False][1]


def _bootstrap(n: int) -> Any:
    return make_particle_filter(
        motion=MOTION,
        measurement=LidarFrameMeasurement(sigma=0.02, state_space=MOTION.state_space),
        num_particles=n,
        compiled=True,
        extractor=ex.mean,
    )


def test_proposal_run_same_seed_same_run_whatever_the_threads_or_calls(
    short_episode: Episode, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The preset's combination (proposal, regularisation, resets drawn from motion-model
    templates, here with a 3-nat threshold so they fire): the same run with 1 or all threads
    and whole episode or step by step; the serial kernels agree with the parallel ones to
    round-off (1e-12 m measured: the proposal's algebra is compiled into each variant, and
    LLVM may fuse its multiply-adds differently in the two)."""
    ep = short_episode
    n = engine.PARALLEL_MIN + 3000

    def go(whole: bool = True, seed: int = 5) -> FilterResult:
        pf = _pf(
            n,
            True,
            regularisation=Regularisation(scale=0.8),
            resetting=Resetting(reset=True, threshold=3.0, average_drop=3.0),
        )
        return run_filter(  # type: ignore[no-any-return]
            pf,
            t=ep.t[:30],
            dt=ep.dt[:30],
            controls=ep.controls[:30],
            measurements=ep.measurements[:30],
            prior=_prior(ep),
            rng=make_rng(seed),
            snapshot_every=10,
            whole_episode=whole,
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
    serial = go()
    np.testing.assert_allclose(serial.means, one.means, rtol=1e-9, atol=1e-10)
    np.testing.assert_array_equal(serial.recovered, one.recovered)
    assert not np.array_equal(go(seed=6).means, one.means)


def test_no_op_kernels_taking_model_records_have_no_cache_index_of_their_own() -> None:
    """The plain engine's stand-ins that take model records are overloads compiled into their
    caller: a cached dispatcher would list every record type it met (a user's too) in its
    cache index, and a process that cannot import that user's module could not load it."""
    import numba.core.registry

    for name in ("reset_probe", "step_noise", "propose"):
        fn = engine._TECHNIQUES_OFF[name]
        assert not isinstance(fn, numba.core.registry.CPUDispatcher), name
