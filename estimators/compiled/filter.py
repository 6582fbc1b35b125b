"""The particle filter on the compiled engine (:mod:`estimators.compiled.step`).

Recommended import: ``from estimators.compiled import make_particle_filter`` (the factory
that builds this class when every part has a kernel).

:class:`CompiledParticleFilter` has the interface of
:class:`~estimators.particle_filter.ParticleFilter` (``reset``, ``step``, ``snapshot``,
``belief``, ``set_belief``) and runs whole episodes in a few compiled calls
(:meth:`CompiledParticleFilter.run_episode`). Its state is an :class:`EngineState`: the
particles as rows ``(d + 2, N)`` (the state, then cos and sin of the yaw), the log-weights
(normalised lazily), the random streams and the reference point of the sums. numba is
imported at the first reset or :meth:`~CompiledParticleFilter.prepare`, not before.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from scipy.special import ndtri

from estimators import extraction
from estimators.base import (
    EpisodeArrays,
    FloatArray,
    Prior,
    Snapshot,
    StepOutput,
    check_particle_settings,
)
from estimators.extraction import Extractor, max_weight
from estimators.kld import KLDSampling
from estimators.recovery import Recovery
from estimators.regularisation import Regularisation
from estimators.resampling import Resampler, multinomial
from estimators.resetting import Resetting, can_invert
from estimators.tempering import Tempering
from estimators.weights import normalize
from models.base import (
    CompilableMeasurement,
    CompilableMotion,
    MeasurementModel,
    MotionModel,
    StateSpace,
)
from models.errors import EstimationError

#: numba's OpenMP workers spin at barriers for 300,000 iterations by default; on cores shared
#: with other work a descheduled spinning thread stalls every step. A short spin (10,000
#: iterations) bridges the serial gap between a step's two parallel regions, then sleeps.
#: Set when the engine is first used, before numba loads its OpenMP layer (GNU OpenMP reads
#: it then), unless OMP_WAIT_POLICY or GOMP_SPINCOUNT is set already; a process that starts
#: numba's threads earlier (``numba.get_num_threads()``) keeps the long default.
GOMP_SPINCOUNT = "10000"


def _tune_openmp() -> None:
    if "OMP_WAIT_POLICY" not in os.environ and "GOMP_SPINCOUNT" not in os.environ:
        os.environ["GOMP_SPINCOUNT"] = GOMP_SPINCOUNT


@dataclass
class EngineState:
    """The particle state between compiled calls (see the module docstring)."""

    P: np.ndarray  #: (d + 2, N)
    Q: np.ndarray  #: spare buffer
    lw: np.ndarray  #: log-weights; normalised: max(lw - lw_off, log tiny)
    cand: np.ndarray  #: spare
    streams: np.ndarray  #: (chunks + 1, 4) uint64
    ref: np.ndarray  #: (d,) reference point (the last weighted mean)
    avg: np.ndarray  #: (2,) augmented MCL's slow and fast log-likelihood averages (NaN: none)
    scratch: Any  #: estimators.compiled.step.Scratch, the step's working arrays
    uniform: bool = True  #: the weights are 1/N
    lw_off: float = 0.0


class Plan(NamedTuple):
    """What the engine needs from the parts, worked out once (pure Python)."""

    motion: NamedTuple
    measurement: NamedTuple
    likelihood: NamedTuple
    check_rows: Callable[[np.ndarray], None] | None
    resampler: str
    extractor: str
    radius: float
    candidates: int


def reset_kernel(measurement: Any) -> bool:
    """Whether the measurement model's kernel can draw resetting's states (an ``invert``
    kernel in :mod:`models.kernels.table`; imports numba)."""
    if not isinstance(measurement, CompilableMeasurement):
        return False
    qk = measurement.measurement_kernel()
    if qk is None:
        return False
    from estimators.compiled import dispatch

    return dispatch.has_invert(qk.model)


def _plan(
    motion: MotionModel, measurement: MeasurementModel, resampler: Any, extractor: Any
) -> Plan:
    from estimators.compiled import COMPILED_RESAMPLERS, compiled_extractor, compiled_support

    reason = compiled_support(motion, measurement, resampler, extractor)
    if reason is not None:
        raise EstimationError(f"compiled=true: no compiled kernel for the {reason}")
    assert isinstance(motion, CompilableMotion) and isinstance(measurement, CompilableMeasurement)
    mrec = motion.motion_kernel()
    qk = measurement.measurement_kernel()
    ext = compiled_extractor(extractor)
    assert mrec is not None and qk is not None and ext is not None
    name, opts = ext
    return Plan(
        motion=mrec,
        measurement=qk.model,
        likelihood=qk.likelihood,
        check_rows=qk.check_rows,
        resampler=COMPILED_RESAMPLERS[resampler],
        extractor=name,
        radius=float(opts.get("radius", extraction.DEFAULT_RADIUS)),
        candidates=int(opts.get("candidates", extraction.DEFAULT_CANDIDATES)),
    )


@dataclass(kw_only=True)
class CompiledParticleFilter:
    """The bootstrap PF of :class:`~estimators.particle_filter.ParticleFilter`, compiled.

    Parameters are that class's (the parts must have kernels; see
    :func:`estimators.compiled.make_particle_filter`). ``recovery`` re-spreads a degenerate
    update in Python between compiled calls; its augmented-MCL averages are tracked by the
    kernel, which returns after each step that injects random particles. ``regularisation``
    (without ``shrink``) roughens the survivors of each resampling in the kernel
    (:mod:`estimators.compiled.techniques`). ``resetting``'s initialisation from the first
    measurement after an unknown start runs that one step on the numpy path's code
    (:meth:`_numpy_step`) between compiled calls; its per-update test (``reset=True``) runs
    in the kernel, which returns before the update of a step where it fires, and the reset and
    the rest of that step run on the numpy path's code (:meth:`_reset_step`). ``kld`` draws
    each resampling's ancestors and count in the kernel, which returns; the survivors are
    gathered into buffers of the new count here (:meth:`_kld_gather`). ``tempering``: the
    kernel returns before the update of a step that needs it, and that update runs on the
    numpy path's code (:meth:`_reset_step`).
    """

    motion: MotionModel
    measurement: MeasurementModel
    num_particles: int
    resampler: Resampler = multinomial
    extractor: Extractor = max_weight
    resample_threshold: float | None = None
    recovery: Recovery | None = None
    regularisation: Regularisation | None = None
    resetting: Resetting | None = None
    kld: KLDSampling | None = None
    tempering: Tempering | None = None
    _plan: Plan = field(init=False, repr=False)
    _state: EngineState | None = field(init=False, repr=False, default=None)
    _rng: np.random.Generator = field(init=False, repr=False)
    _last_rows: FloatArray = field(init=False, repr=False, default_factory=lambda: np.zeros((0, 2)))

    def __post_init__(self) -> None:
        check_particle_settings(self.num_particles, self.resample_threshold)
        self._plan = _plan(self.motion, self.measurement, self.resampler, self.extractor)
        reg = self.regularisation
        if reg is not None:
            if reg.shrink:
                raise EstimationError(
                    "compiled=true: no compiled kernel for pf.regularisation.shrink"
                )
            reg.inflate(np.eye(self.state_space.dim), 1, self.state_space)  # checks dims
        rst = self.resetting
        if rst is not None and rst.reset and not reset_kernel(self.measurement):
            raise EstimationError(
                "compiled=true: no compiled kernel for pf.resetting.reset with "
                f"{type(self.measurement).__name__}"
            )
        if rst is not None and rst.active and not can_invert(self.measurement):
            raise EstimationError(
                f"resetting needs a measurement model that can invert its measurement; "
                f"{type(self.measurement).__name__} has no invert()"
            )

    # -- which kernels, and compiling them ------------------------------------------------------

    @property
    def state_space(self) -> StateSpace:
        return self.motion.state_space

    @property
    def uses_compiled(self) -> bool:
        """Always true: this filter runs on the compiled kernels."""
        return True

    @property
    def variant(self) -> str:
        """``"parallel"`` from :data:`estimators.compiled.step.PARALLEL_MIN` particles on."""
        from estimators.compiled import step

        n = self.num_particles if self.kld is None else max(self.num_particles, self._kld_max)
        return "parallel" if n >= step.PARALLEL_MIN else "serial"

    @property
    def _kld_max(self) -> int:
        return 0 if self.kld is None else self.kld.max_particles

    @property
    def count(self) -> int:
        """The current particle count (``num_particles`` unless KLD-sampling adapts it)."""
        return int(self._s.P.shape[1])

    def _engine(self) -> Any:
        _tune_openmp()  # before numba loads its OpenMP layer (at the first parallel call)
        from estimators.compiled import dispatch, step

        missing = dispatch.check_registered(self._plan.motion, self._plan.measurement)
        if missing is not None:
            raise EstimationError(f"compiled=true: no compiled kernel for the {missing}")
        return step

    def _signature(self) -> tuple[Any, ...]:
        """The numba argument types of this filter's episode call."""
        import numba

        step = self._engine()
        d = self.state_space.dim
        p = np.zeros((d + 2, 1))
        f1 = np.zeros(1)
        i1 = np.zeros(1, dtype=np.int64)
        args = (
            self._plan.motion,
            self._plan.measurement,
            self._plan.likelihood,
            self._extractor(step),
            self._geometry(step),
            self._settings(step),
            step.Buffers(P=p, Q=p, lw=f1, cand=f1, streams=np.zeros((1, 4), np.uint64), ref=f1,
                         avg=f1),
            step.scratch(1, self._geometry(step)),
            step.Inputs(ctrl_data=np.zeros((1, 1)), ctrl_start=i1, dts=f1,
                        row_data=np.zeros((1, 1)), row_start=i1),
            step.Outputs(means=np.zeros((1, 1)), covs=np.zeros((1, 1, 1)), ess=f1, ll=f1,
                         flags=i1),
            0, 0, True, 0.0,
        )  # fmt: skip
        return tuple(numba.typeof(a) for a in args)

    @property
    def will_compile(self) -> bool:
        """Whether :meth:`prepare` compiles (this specialisation is neither compiled in this
        process nor in numba's on-disk cache)."""
        from estimators.compiled import cache

        step = self._engine()
        return not cache.is_ready(self._episode(step), self._signature())

    def prepare(self) -> float:
        """Compile (or load from numba's cache) the episode kernel this filter runs; returns
        the seconds taken (``jit_s``). Only this filter's specialisation (its models,
        serial or parallel) is compiled; later filters with the same parts reuse it."""
        step = self._engine()
        t0 = time.perf_counter()
        self._episode(step).compile(self._signature())
        return time.perf_counter() - t0

    def _episode(self, step: Any) -> Any:
        plan = self._plan
        tag = step.record_tag(plan.motion, plan.measurement, plan.likelihood)
        return step.episode(self.variant, tag, techniques=self._techniques)

    @property
    def _techniques(self) -> bool:
        """Whether a robustness technique runs in the kernel (else the plain engine, which
        compiles faster, serves the run)."""
        rst = self.resetting
        return (
            self.regularisation is not None
            or (rst is not None and rst.reset)
            or self.kld is not None
            or self.tempering is not None
        )

    def _probe(self) -> int:
        rst = self.resetting
        return rst.probe if rst is not None and rst.reset else 1

    def _geometry(self, step: Any) -> Any:
        ss = self.state_space
        return step.geometry(ss.dim, ss.pose_indices, ss.angle_indices)

    def _extractor(self, step: Any) -> Any:
        plan = self._plan
        if plan.extractor == "subtractive":
            return step.Subtractive(radius=plan.radius, candidates=plan.candidates)
        return step.EXTRACTORS[plan.extractor]()

    def _settings(self, step: Any) -> Any:
        from estimators.compiled import dispatch, resample

        plan = self._plan
        uniforms, normals = dispatch.draws_per_particle(plan.motion)
        rec = self.recovery
        inject = rec is not None and rec.inject
        reg = self.regularisation
        d = self.state_space.dim
        dims = list(range(d)) if reg is None or reg.dims is None else list(reg.dims)
        # With KLD-sampling the bandwidth depends on each resampling's count: the survivors are
        # roughened in Python (_kld_gather).
        reg_h = (
            0.0
            if reg is None or self.kld is not None
            else reg.bandwidth(self.num_particles, len(dims))
        )
        kld = self.kld
        rst = self.resetting
        reset = rst is not None and rst.reset
        return step.Settings(
            resampler=resample.RESAMPLER_CODES[plan.resampler],
            threshold=0.0 if self.resample_threshold is None else float(self.resample_threshold),
            uniforms=uniforms,
            normals=normals,
            stop_on_degenerate=True,
            inject=inject,
            alpha_slow=float(rec.alpha_slow) if rec is not None else 0.0,
            alpha_fast=float(rec.alpha_fast) if rec is not None else 0.0,
            min_drop=float(rec.min_drop) if rec is not None else 0.0,
            reg_h=float(reg_h),
            reg_dims=np.array(dims, dtype=np.int64),
            reset=reset,
            reset_threshold=float(rst.threshold) if rst is not None else 0.0,
            heading_std=float(rst.heading_std) if rst is not None else 0.0,
            average_drop=float(rst.average_drop or 0.0) if rst is not None else 0.0,
            reset_alpha_fast=float(rst.alpha_fast) if rst is not None else 0.0,
            reset_alpha_slow=float(rst.alpha_slow) if rst is not None else 0.0,
            kld=kld is not None,
            kld_bins=np.array(kld.bin_size if kld is not None else (1.0, 1.0, 1.0)),
            kld_min=int(kld.min_particles) if kld is not None else 0,
            kld_max=int(kld.max_particles) if kld is not None else 0,
            kld_batch=int(kld.batch) if kld is not None else 1,
            kld_epsilon=float(kld.epsilon) if kld is not None else 1.0,
            kld_z=float(ndtri(1.0 - kld.delta)) if kld is not None else 0.0,
            temper_fraction=(
                float(self.tempering.ess_fraction) if self.tempering is not None else 0.0
            ),
            gather_rows=dispatch.gather_rows(plan.motion, self.state_space.dim + 2),
        )

    # -- the belief -----------------------------------------------------------------------------

    @property
    def _s(self) -> EngineState:
        if self._state is None:
            raise EstimationError("the particle filter has no belief yet: call reset() first")
        return self._state

    def _write_particles(self, particles: FloatArray) -> None:
        s = self._s
        d = self.state_space.dim
        iyaw = self.state_space.pose_indices[2]
        s.P[:d] = particles.T
        s.P[d] = np.cos(particles[:, iyaw])
        s.P[d + 1] = np.sin(particles[:, iyaw])

    @property
    def particles(self) -> FloatArray:
        """The ``(N, d)`` particles (a copy)."""
        return np.ascontiguousarray(self._s.P[: self.state_space.dim].T)

    def _log_weights(self) -> FloatArray:
        s = self._s
        n = self.count
        if s.uniform:
            return np.full(n, -np.log(n))
        return np.asarray(np.maximum(s.lw - s.lw_off, np.log(np.finfo(float).tiny)))

    def belief(self) -> tuple[FloatArray, FloatArray]:
        """Copies of the particles ``(N, d)`` and their normalised log-weights ``(N,)``."""
        return self.particles, self._log_weights()

    def set_belief(self, particles: FloatArray, log_weights: FloatArray) -> None:
        """Replace the belief; log-weights are normalised here."""
        p = np.asarray(particles, dtype=np.float64)
        d = self.state_space.dim
        if self.kld is not None and p.ndim == 2 and p.shape[0] >= 1 and p.shape[1] == d:
            if p.shape[0] != self.count:
                self._resize(p.shape[0])
        elif p.shape != (self.num_particles, d):
            raise EstimationError(f"set_belief: particles must be {(self.num_particles, d)}")
        w, lse = normalize(np.asarray(log_weights, dtype=np.float64))
        if not np.isfinite(lse):
            w = np.full(p.shape[0], 1.0 / p.shape[0])
        s = self._s
        self._write_particles(p)
        s.lw[:] = np.log(np.maximum(w, np.finfo(float).tiny))
        s.uniform = False
        s.lw_off = 0.0
        s.ref[:] = self.state_space.weighted_mean(p, w)

    def snapshot(self) -> Snapshot:
        return Snapshot(particles=self.particles, weights=np.exp(self._log_weights()))

    # -- the Estimator interface ----------------------------------------------------------------

    def reset(self, prior: Prior, rng: np.random.Generator) -> None:
        from estimators.compiled import streams

        step = self._engine()
        n = self.num_particles
        if self.kld is not None and prior.kind == "unknown":
            n = self.kld.max_particles  # as the numpy path: the most spread belief
        d = self.state_space.dim
        self._rng = rng
        if self.recovery is not None:
            self.recovery.reset()
        if self.resetting is not None:
            self.resetting.start(prior.kind == "unknown")
        particles = self.state_space.lift_poses(prior.sample_poses(n, rng))
        p = np.empty((d + 2, n))
        self._state = EngineState(
            P=p,
            Q=np.empty_like(p),
            lw=np.empty(n),
            cand=np.empty(n),
            streams=streams.new_streams(rng, streams.n_chunks(max(n, self._kld_max)) + 1),
            ref=self.state_space.weighted_mean(particles, np.full(n, 1.0 / n)),
            avg=np.full(2, np.nan),
            scratch=step.scratch(n, self._geometry(step), self._probe(), self._kld_max),
        )
        self._write_particles(particles)

    def _resize(self, n: int) -> None:
        """Buffers for ``n`` particles (KLD-sampling changed the count); the caller writes
        the particles and weights."""
        step = self._engine()
        s = self._s
        d = self.state_space.dim
        s.P = np.empty((d + 2, n))
        s.Q = np.empty_like(s.P)
        s.lw = np.empty(n)
        s.cand = np.empty(n)
        avg = s.scratch.reset_avg.copy()
        s.scratch = step.scratch(n, self._geometry(step), self._probe(), self._kld_max)
        s.scratch.reset_avg[:] = avg

    def step(self, dt: float, control: FloatArray, measurement: FloatArray) -> StepOutput:
        arrays = self._run(
            dt=np.array([float(dt)]), controls=[control], rows=[measurement], snapshot_every=0
        )
        return StepOutput(
            mean=arrays.means[0],
            cov=arrays.covs[0],
            ess=float(arrays.ess[0]),
            resampled=bool(arrays.resampled[0]),
            updated=bool(arrays.updated[0]),
            log_likelihood=float(arrays.log_likelihood[0]),
            recovered=bool(arrays.recovered[0]),
            particle_count=int(arrays.particle_count[0])
            if arrays.particle_count is not None
            else self.count,
        )

    def run_episode(
        self,
        *,
        dt: FloatArray,
        controls: Sequence[FloatArray] | FloatArray,
        rows: Sequence[FloatArray],
        snapshot_every: int = 50,
        progress: Callable[[int], None] | None = None,
    ) -> EpisodeArrays:
        """All steps in as few compiled calls as possible (after :meth:`reset`).

        The kernel returns at each snapshot step, after each degenerate step (so the
        recovery's re-spread runs) and after each step where augmented MCL injects;
        ``step_time`` spreads each call's time evenly over its steps.
        """
        return self._run(
            dt=dt, controls=controls, rows=rows, snapshot_every=snapshot_every, progress=progress
        )

    # -- running the kernel ---------------------------------------------------------------------

    def _inputs(
        self, step: Any, dt: FloatArray, controls: Sequence[FloatArray] | FloatArray, rows: Any
    ) -> Any:
        n_steps = len(dt)
        if len(controls) != n_steps or len(rows) != n_steps:
            raise EstimationError("run_episode: dt, controls and rows must have one entry a step")
        ctrl = np.asarray(controls, dtype=np.float64) if not isinstance(controls, list) else None
        if ctrl is not None and ctrl.ndim == 2:  # one 1-D control a step: one row each
            ctrl_data = np.ascontiguousarray(ctrl)
            ctrl_start = np.arange(n_steps + 1, dtype=np.int64)
        else:
            parts = [np.atleast_2d(np.asarray(c, dtype=np.float64)) for c in controls]
            parts = [c.reshape(-1, c.shape[-1]) if c.size else c.reshape(0, 3) for c in parts]
            ctrl_start = np.zeros(n_steps + 1, dtype=np.int64)
            np.cumsum([c.shape[0] for c in parts], out=ctrl_start[1:])
            ctrl_data = np.ascontiguousarray(np.concatenate(parts)) if parts else np.zeros((0, 3))
        # One Python pass over the steps (this is most of a 1000-particle run's Python time).
        f64 = np.dtype(np.float64)
        rs_ = [r if type(r) is np.ndarray and r.dtype == f64 else np.asarray(r, f64) for r in rows]
        nonempty = []
        counts = []
        for r in rs_:
            if r.size == 0:
                counts.append(0)
            elif r.ndim == 2:
                nonempty.append(r)
                counts.append(r.shape[0])
            else:
                nonempty.append(r.reshape(1, -1))
                counts.append(1)
        row_start = np.zeros(n_steps + 1, dtype=np.int64)
        row_start[1:] = counts
        np.cumsum(row_start, out=row_start)
        row_data = np.ascontiguousarray(np.concatenate(nonempty)) if nonempty else np.zeros((0, 1))
        if self._plan.check_rows is not None and row_data.shape[0]:
            self._plan.check_rows(row_data)
        return step.Inputs(
            ctrl_data=ctrl_data,
            ctrl_start=ctrl_start,
            dts=np.ascontiguousarray(np.asarray(dt, dtype=np.float64)),
            row_data=row_data,
            row_start=row_start,
        ), rs_

    def _run(
        self,
        *,
        dt: FloatArray,
        controls: Sequence[FloatArray] | FloatArray,
        rows: Sequence[FloatArray],
        snapshot_every: int,
        progress: Callable[[int], None] | None = None,
    ) -> EpisodeArrays:
        step = self._engine()
        t_prep = time.perf_counter()
        s = self._s
        d = self.state_space.dim
        n_steps = len(dt)
        inputs, raw_rows = self._inputs(step, dt, controls, rows)
        out = step.Outputs(
            means=np.full((n_steps, d), np.nan),
            covs=np.full((n_steps, d, d), np.nan),
            ess=np.full(n_steps, np.nan),
            ll=np.full(n_steps, np.nan),
            flags=np.zeros(n_steps, dtype=np.int64),
        )
        geo = self._geometry(step)
        cfg = self._settings(step)
        ext = self._extractor(step)
        episode = self._episode(step)
        plan = self._plan
        step_time = np.zeros(n_steps)
        recovered = np.zeros(n_steps, dtype=bool)
        counts = np.zeros(n_steps, dtype=np.int64)
        snapshots: dict[int, Snapshot] = {}
        prep = time.perf_counter() - t_prep
        k = 0
        while k < n_steps:
            if snapshot_every > 0:
                nxt = min(((k // snapshot_every) + 1) * snapshot_every, n_steps - 1)
                k1 = k + 1 if k % snapshot_every == 0 else nxt + 1
                k1 = min(k1, n_steps)
            else:
                k1 = n_steps
            t0 = time.perf_counter()
            k_py = self._numpy_step_at(raw_rows, k, k1)
            if k_py == k:
                control = controls[k]
                recovered[k] = self._numpy_step(k, float(dt[k]), control, raw_rows[k], out)
                counts[k] = self.count
                step_time[k] = time.perf_counter() - t0 + prep
                prep = 0.0
                if snapshot_every > 0 and (k % snapshot_every == 0 or k == n_steps - 1):
                    snapshots[k] = self.snapshot()
                if progress is not None:
                    progress(k)
                k += 1
                continue
            k1 = k_py
            buf = step.Buffers(
                P=s.P, Q=s.Q, lw=s.lw, cand=s.cand, streams=s.streams, ref=s.ref, avg=s.avg
            )
            k_next, s.P, s.Q, s.lw, s.cand, s.uniform, s.lw_off = episode(
                plan.motion, plan.measurement, plan.likelihood, ext, geo, cfg, buf, s.scratch,
                inputs, out, k, k1, s.uniform, float(s.lw_off),
            )  # fmt: skip
            k_next = int(k_next)
            counts[k:k_next] = self.count
            if k_next > k:
                last = k_next - 1
                flags = int(out.flags[last])
                if flags & step.FLAG_KLD:
                    counts[last] = self._kld_gather(out.covs[last])
                if flags & step.FLAG_RECOVERED:
                    self._last_rows = raw_rows[last]
                    self._after_degenerate()
                if flags & step.FLAG_INJECT:
                    recovered[last] = self._inject(out.means[last])
                step_time[k:k_next] = (time.perf_counter() - t0 + prep) / (k_next - k)
                t0 = time.perf_counter()
                prep = 0.0
                if snapshot_every > 0 and (last % snapshot_every == 0 or last == n_steps - 1):
                    snapshots[last] = self.snapshot()
                if progress is not None:
                    for j in range(k, k_next):
                        progress(j)
            if k_next < k1 and out.flags[k_next] & (step.FLAG_RESET | step.FLAG_TEMPER):
                # Resetting's test fired, or tempering is needed, before this step's update:
                # finish the step on the numpy path's code.
                reset = bool(out.flags[k_next] & step.FLAG_RESET)
                recovered[k_next] = self._reset_step(k_next, raw_rows[k_next], out, reset)
                counts[k_next] = self.count
                step_time[k_next] = time.perf_counter() - t0 + prep
                prep = 0.0
                if snapshot_every > 0 and (k_next % snapshot_every == 0 or k_next == n_steps - 1):
                    snapshots[k_next] = self.snapshot()
                if progress is not None:
                    progress(k_next)
                k_next += 1
            k = k_next
        flags_all = out.flags
        return EpisodeArrays(
            means=out.means,
            covs=out.covs,
            ess=out.ess,
            log_likelihood=out.ll,
            resampled=(flags_all & step.FLAG_RESAMPLED) != 0,
            updated=(flags_all & step.FLAG_UPDATED) != 0,
            recovered=((flags_all & step.FLAG_RECOVERED) != 0) | recovered,
            step_time=step_time,
            snapshots=snapshots,
            particle_count=counts,
        )

    def _kld_gather(self, cov: FloatArray) -> int:
        """After the kernel's KLD-sampling: the ``Scratch.kld_count`` survivors into buffers of
        that count, uniform weights; with regularisation, roughened by the numpy path's kernel
        (its bandwidth for the new count) and ``cov`` made the regularised density's. Returns
        the count."""
        s = self._s
        m = int(s.scratch.kld_count[0])
        anc = s.scratch.anc[:m].copy()
        survivors = np.ascontiguousarray(s.P[: self.state_space.dim, anc].T)
        reg = self.regularisation
        if reg is not None:
            survivors = reg.jitter(survivors, cov, self.state_space, self._rng)
            cov[:] = reg.inflate(cov, m, self.state_space)
        if m != self.count:
            self._resize(m)
        self._write_particles(survivors)
        s.uniform = True
        s.lw_off = 0.0
        return m

    # -- the steps that run on the numpy path's code ------------------------------------------

    def _numpy_step_at(self, rows: Sequence[np.ndarray], k0: int, k1: int) -> int:
        """The first step in ``k0 .. k1-1`` that runs on the numpy path's code (``k1`` if
        none): the first step with measurement rows while resetting's initialisation is
        pending."""
        rst = self.resetting
        if rst is None or not rst._pending_init:
            return k1
        for j in range(k0, k1):
            if rows[j].size:
                return j
        return k1

    def _numpy_twin(self) -> Any:
        from estimators.particle_filter import ParticleFilter

        return ParticleFilter(
            motion=self.motion,
            measurement=self.measurement,
            num_particles=self.count,
            resampler=self.resampler,
            extractor=self.extractor,
            resample_threshold=self.resample_threshold,
            regularisation=self.regularisation,
            resetting=self.resetting,
            kld=self.kld,
            tempering=self.tempering,
        )

    def _numpy_step(
        self, k: int, dt: float, control: FloatArray, rows: FloatArray, out: Any
    ) -> bool:
        """Step ``k`` by :meth:`estimators.particle_filter.ParticleFilter.step` on this
        filter's belief and generator (outputs into ``out``; see :meth:`_adopt`)."""
        twin = self._numpy_twin()
        particles, lw = self.belief()
        twin._rng = self._rng
        twin._particles, twin._log_weights = particles, lw
        return self._adopt(k, twin, twin.step(dt, control, rows), rows, out)

    def _reset_step(self, k: int, rows: FloatArray, out: Any, reset: bool = True) -> bool:
        """Step ``k`` after the kernel returned before its update (the particles are moved,
        the weights the prior ones): with ``reset`` the reset
        (:meth:`estimators.resetting.Resetting.replace`), then the update (tempered if
        needed) and the rest of the step on the numpy path's code, from the run's
        generator."""
        twin = self._numpy_twin()
        particles, lw = self.belief()
        twin._rng = self._rng
        ll = self.measurement.log_likelihood(rows, particles)
        if reset:
            rst = self.resetting
            assert rst is not None
            particles, ll = rst.replace(
                particles, ll, rows, self.measurement, self.state_space, self._rng
            )
        twin._particles, twin._log_weights = particles, lw
        return self._adopt(k, twin, twin._update(ll, rows, reset), rows, out)

    def _adopt(self, k: int, twin: Any, o: StepOutput, rows: FloatArray, out: Any) -> bool:
        """Take the belief and the outputs of step ``k`` the numpy ``twin`` ran; then this
        filter's recovery, as after a compiled step. Returns whether augmented MCL injected."""
        from estimators.compiled import step as engine

        self.set_belief(twin._particles, twin._log_weights)
        out.means[k] = o.mean
        out.covs[k] = o.cov
        out.ess[k] = o.ess
        out.ll[k] = o.log_likelihood
        flags = engine.FLAG_UPDATED if o.updated else 0
        flags |= engine.FLAG_RESAMPLED if o.resampled else 0
        flags |= engine.FLAG_RECOVERED if o.recovered else 0
        out.flags[k] = flags
        if o.recovered and not o.updated:
            self._last_rows = rows
            self._after_degenerate()
        rec = self.recovery
        if rec is None or not rec.inject or not o.updated:
            return False
        avg = self._s.avg  # augmented MCL's averages, updated as the kernel does
        if avg[0] == avg[0]:
            avg[0] += rec.alpha_slow * (o.log_likelihood - avg[0])
            avg[1] += rec.alpha_fast * (o.log_likelihood - avg[1])
        else:
            avg[:] = o.log_likelihood
        if o.resampled and avg[0] - avg[1] > rec.min_drop:
            return self._inject(o.mean)
        return False

    # -- the recovery hooks (Python, between compiled calls) ------------------------------------

    def _after_degenerate(self) -> None:
        """After a step whose every log-weight was -inf/NaN (the update was dropped): without a
        recovery strategy the previous weights stay; with one the particles are re-spread and
        weighted with that step's rows, as on the numpy path."""
        if self.recovery is None:
            return
        particles, lw = self.belief()
        w, _ = normalize(lw)
        new, new_lw, _ = self.recovery.degenerate(
            particles, w, self._last_rows, self.measurement, self.state_space, self._rng
        )
        self.set_belief(new, new_lw)

    def _inject(self, estimate: FloatArray) -> bool:
        """Augmented MCL's injection after a resampling the kernel flagged: each particle is
        replaced by a random pose with probability ``inject_fraction`` (the draws of
        :meth:`estimators.recovery.Recovery.after_update`, from the run's generator)."""
        rec = self.recovery
        assert rec is not None
        particles = self.particles
        replace = self._rng.random(len(particles)) < rec.inject_fraction
        if not replace.any():
            return False
        particles[replace] = rec.random_states(
            int(replace.sum()), particles, estimate, self.state_space, self._rng
        )
        self._write_particles(particles)
        return True
