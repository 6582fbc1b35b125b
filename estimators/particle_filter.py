"""The bootstrap particle filter of the report (Algorithm 1), vectorised over particles.

Recommended import: ``from estimators.particle_filter import ParticleFilter``.

One step, for ``N`` particles ``(N, d)`` with normalised log-weights ``lw``:

1. predict: ``x_i ~ p(x | x_i, u, dt)`` with the motion model's :meth:`sample`;
2. update (when the step has measurement rows): ``lw_i += log p(z | x_i)``, normalised with
   log-sum-exp; the log-normaliser is the predictive log-likelihood of ``z``;
3. extract the estimate from the weighted particles (``max_weight``: the report's method);
4. resample after each update (the report's choice) or only when the ESS falls below
   ``resample_threshold * N``.

If every log-weight is ``-inf``/NaN (a measurement far from every particle) the filter does not
divide by zero: the update is dropped, the weights stay as they were, and ``recovered`` is set
on that step so the run counts it. A ``recovery`` strategy (:mod:`estimators.recovery`)
then re-spreads and re-weights the particles (:meth:`ParticleFilter._after_degenerate`, both
paths); with injection (augmented MCL) it also replaces particles after resampling, between
steps, which runs on the numpy path.

Two implementations, one behaviour
----------------------------------
``compiled`` picks how a step is computed:

* the **numpy path** calls the models' :meth:`~models.base.MotionModel.sample` and
  :meth:`~models.base.MeasurementModel.log_likelihood` and the resampler/extractor callables:
  any user-written model or part works;
* the **compiled path** (:mod:`estimators._kernels`, numba) fuses the whole step for the built-in
  parts: :class:`~models.motion.SeedMotion` with :class:`~models.measurement.SeedPylonMeasurement`
  (exact types), the four resamplers of :mod:`estimators.resampling`, and the ``max_weight``,
  ``mean`` and (fast) ``subtractive`` extractors, the latter with any ``radius`` and
  ``candidates`` bound by :func:`estimators.extraction.make` (``subtractive_exact`` runs on the
  numpy path). It draws its random numbers from per-chunk streams seeded from the run's
  generator, so the same seed gives the same run whatever the number of threads; the numbers
  differ from the numpy path's, so the two agree statistically (and exactly when fed the same
  draws; see ``tests/test_compiled.py``).

``compiled="auto"`` (default) uses the compiled path when every part is built-in *and* the
kernels are compiled or in numba's on-disk cache (so a short run never waits ~30 s for a first
compile; ``python -m estimators._kernels`` or any ``compiled=True`` run builds the cache), else
numpy; ``True`` insists (compiling if needed; a clear error naming the part that has no
kernel); ``False`` is numpy. The two paths draw different random numbers: pin ``compiled`` to
reproduce a run exactly across machines whose caches differ.
:meth:`ParticleFilter.run_episode` runs many steps in one compiled call (what
:func:`estimators.run.run_filter` uses); :meth:`step` stays the one-step interface.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from estimators import extraction, resampling
from estimators.base import FloatArray, Prior, Snapshot, StepOutput
from estimators.extraction import Extractor, max_weight
from estimators.kld import KLDSampling
from estimators.proposal import LinearisedProposal
from estimators.recovery import Recovery
from estimators.regularisation import Regularisation
from estimators.resampling import Resampler, multinomial
from estimators.resetting import Resetting, can_invert
from estimators.tempering import Tempering, next_exponent
from estimators.weights import ess, normalize
from models.base import POSE_SPACE, MeasurementModel, MotionModel, StateSpace
from models.errors import EstimationError
from models.measurement import SeedPylonMeasurement
from models.motion import CONTROL_YAW, SeedMotion

#: Resamplers and extractors that have compiled kernels (by identity: a wrapped or user
#: function takes the numpy path; see :func:`compiled_extractor` for bound options).
COMPILED_RESAMPLERS: dict[Resampler, str] = {
    resampling.multinomial: "multinomial",
    resampling.stratified: "stratified",
    resampling.systematic: "systematic",
    resampling.residual: "residual",
}
COMPILED_EXTRACTORS: dict[Extractor, str] = {
    extraction.max_weight: "max_weight",
    extraction.mean: "mean",
    extraction.subtractive: "subtractive",
}
_FLAG_RESAMPLED, _FLAG_UPDATED, _FLAG_RECOVERED = 1, 2, 4


@dataclass(frozen=True, kw_only=True)
class EpisodeArrays:
    """Per-step outputs of :meth:`ParticleFilter.run_episode` (the fields of a FilterResult)."""

    means: FloatArray
    covs: FloatArray
    ess: FloatArray
    log_likelihood: FloatArray
    resampled: np.ndarray
    updated: np.ndarray
    recovered: np.ndarray
    step_time: FloatArray
    snapshots: dict[int, Snapshot]


def _kernels_ready() -> bool:
    from estimators import _kernels

    return _kernels.cache_ready()


def compiled_extractor(extractor: Any) -> tuple[str, dict[str, Any]] | None:
    """``(name, options)`` if ``extractor`` has a kernel, else ``None``.

    A kernel extractor is one of :data:`COMPILED_EXTRACTORS` itself or a ``functools.partial``
    of one with keyword options only (what :func:`estimators.extraction.make` returns, e.g.
    ``make("subtractive", radius=0.5)``); the options are validated as ``make`` does.
    """
    func, opts = extractor, {}
    if isinstance(extractor, functools.partial):
        if extractor.args:
            return None
        func, opts = extractor.func, dict(extractor.keywords)
    try:
        name = COMPILED_EXTRACTORS.get(func)
    except TypeError:  # an unhashable callable
        return None
    if name is None or set(opts) - set(extraction.options(name)):
        return None
    extraction.make(name, **opts)  # the clear error of an invalid option value
    return name, opts


def compiled_support(
    motion: MotionModel, measurement: MeasurementModel, resampler: Any, extractor: Any
) -> str | None:
    """``None`` if the compiled path covers these parts, else the reason it does not."""
    if type(motion) is not SeedMotion:
        return f"motion model {type(motion).__name__} (kernels exist for SeedMotion)"
    if type(measurement) is not SeedPylonMeasurement:
        return (
            f"measurement model {type(measurement).__name__} "
            "(kernels exist for SeedPylonMeasurement)"
        )
    if motion.state_space != POSE_SPACE or measurement.state_space != POSE_SPACE:
        return "state space other than [x, y, yaw]"
    if resampler not in COMPILED_RESAMPLERS:
        return f"resampler {getattr(resampler, '__name__', resampler)!r}"
    if compiled_extractor(extractor) is None:
        fn = extractor.func if isinstance(extractor, functools.partial) else extractor
        return f"extractor {getattr(fn, '__name__', fn)!r}"
    return None


@dataclass(kw_only=True)
class ParticleFilter:
    """Bootstrap PF composing a motion model, a measurement model, a resampler and an extractor.

    Parameters
    ----------
    motion, measurement :
        Model objects (:mod:`models`); the PF uses ``sample`` and ``log_likelihood``.
    num_particles : int
        ``N``.
    resampler : callable
        ``(rng, weights, N) -> ancestors`` (:mod:`estimators.resampling`).
    extractor : callable
        ``(particles, weights, state_space) -> estimate`` (:mod:`estimators.extraction`).
    resample_threshold : float or None
        ``None``: resample after every update. Otherwise resample when ``ESS < threshold * N``.
    compiled : True, False or "auto"
        The compiled (numba) path for built-in parts, the numpy path, or the compiled path
        whenever every part has a kernel (see the module docstring).
    recovery : Recovery or None
        What to do with a degenerate or lost belief (:mod:`estimators.recovery`); ``None``:
        drop a degenerate update and keep the weights.
    regularisation : Regularisation or None
        Gaussian-kernel roughening after each resampling (:mod:`estimators.regularisation`);
        the reported covariance is then the regularised density's. ``None``: off.
    tempering : Tempering or None
        Progressive correction of updates that would collapse the ESS
        (:mod:`estimators.tempering`). ``None``: off.
    kld : KLDSampling or None
        Adaptive particle count at each resampling (:mod:`estimators.kld`); the filter starts
        with ``num_particles`` after a known start and with ``kld.max_particles`` after an
        unknown one (a prior spread over the whole region is the most spread belief there is).
        ``None``: a fixed count.
    resetting : Resetting or None
        Measurement-driven initialisation and sensor resetting (:mod:`estimators.resetting`);
        needs a measurement model with ``invert``. ``None``: off.
    proposal : LinearisedProposal or None
        Draw particles from the linearised optimal proposal instead of the motion model on
        steps with a measurement, with exact weights (:mod:`estimators.proposal`). ``None``:
        the bootstrap proposal. Not combined with ``tempering``.

    Notes
    -----
    These techniques run on the numpy path (a filter using any of them never takes the
    compiled path); all default to off, which is the report's filter.
    """

    motion: MotionModel
    measurement: MeasurementModel
    num_particles: int
    resampler: Resampler = multinomial
    extractor: Extractor = max_weight
    resample_threshold: float | None = None
    compiled: bool | str = "auto"
    recovery: Recovery | None = None
    regularisation: Regularisation | None = None
    tempering: Tempering | None = None
    kld: KLDSampling | None = None
    resetting: Resetting | None = None
    proposal: LinearisedProposal | None = None
    _particles: FloatArray = field(init=False, repr=False)
    _log_weights: FloatArray = field(init=False, repr=False)
    _rng: np.random.Generator = field(init=False, repr=False)
    _last_weights: FloatArray = field(init=False, repr=False)
    _use_compiled: bool = field(init=False, repr=False, default=False)
    _compiled_reason: str | None = field(init=False, repr=False, default=None)
    _cstate: dict[str, Any] = field(init=False, repr=False, default_factory=dict)
    _last_rows: FloatArray = field(init=False, repr=False, default_factory=lambda: np.zeros((0, 2)))

    def __post_init__(self) -> None:
        if self.num_particles < 1:
            raise EstimationError(f"particles must be >= 1, got {self.num_particles}")
        if self.resample_threshold is not None and not 0 < self.resample_threshold <= 1:
            raise EstimationError(
                f"resample_threshold must be in (0, 1] or null, got {self.resample_threshold}"
            )
        if not (isinstance(self.compiled, bool) or self.compiled == "auto"):
            raise EstimationError(f"compiled must be true, false or auto, got {self.compiled!r}")
        reason = compiled_support(self.motion, self.measurement, self.resampler, self.extractor)
        if reason is None and self.recovery is not None and self.recovery.inject:
            reason = "recovery=augmented (its injection runs between steps)"
        if (
            self.resetting is not None
            and self.resetting.active
            and not can_invert(self.measurement)
        ):
            raise EstimationError(
                f"resetting needs a measurement model that can invert its measurement; "
                f"{type(self.measurement).__name__} has no invert()"
            )
        if self.proposal is not None and self.tempering is not None:
            raise EstimationError("the linearised proposal and tempering cannot be combined")
        techniques = [
            name
            for name, on in (
                ("regularisation", self.regularisation is not None),
                ("tempering", self.tempering is not None),
                ("kld", self.kld is not None),
                ("resetting", self.resetting is not None and self.resetting.active),
                ("proposal", self.proposal is not None),
            )
            if on
        ]
        if reason is None and techniques:
            reason = f"{', '.join(techniques)} (numpy path only)"
        if self.compiled is True and reason is not None:
            raise EstimationError(f"compiled=true: no compiled kernel for the {reason}")
        self._compiled_reason = reason
        self._use_compiled = reason is None and (
            self.compiled is True or (self.compiled == "auto" and _kernels_ready())
        )

    def prepare(self) -> float:
        """Compile (or load from numba's cache) the kernels this filter can use; returns seconds.

        Call it before timing a run. Afterwards a ``compiled="auto"`` filter whose parts all
        have kernels runs on the compiled path whatever the state of the cache, so one config
        gives the same numbers on every machine (``python -m eval`` calls it and reports the
        time as ``jit_s``, outside ``runtime_s``). A no-op (0 s) on the numpy path.
        """
        if not self.can_compile:
            return 0.0
        from estimators import _kernels

        seconds = _kernels.warm()
        self._use_compiled = True
        return seconds

    @property
    def can_compile(self) -> bool:
        """Whether every part has a kernel and ``compiled`` allows them (see :meth:`prepare`)."""
        return self.compiled is not False and self._compiled_reason is None

    @property
    def uses_compiled(self) -> bool:
        """Whether steps run on the compiled kernels."""
        return self._use_compiled

    @property
    def state_space(self) -> StateSpace:
        return self.motion.state_space

    @property
    def particles(self) -> FloatArray:
        """The ``(N, d)`` particles (a copy on the compiled path)."""
        if self._use_compiled:
            return np.ascontiguousarray(self._cstate["P"][:3].T)
        return self._particles

    # -- belief access shared by both paths (for recovery strategies) -----------------------

    def belief(self) -> tuple[FloatArray, FloatArray]:
        """Copies of the particles ``(N, d)`` and their normalised log-weights ``(N,)``."""
        if not self._use_compiled:
            return self._particles.copy(), self._log_weights.copy()
        return self.particles, self._compiled_log_weights()

    def set_belief(self, particles: FloatArray, log_weights: FloatArray) -> None:
        """Replace the belief (both paths); log-weights are normalised here."""
        p = np.asarray(particles, dtype=np.float64)
        varying = self.kld is not None and not self._use_compiled
        if varying and p.ndim == 2 and p.shape[0] >= 1 and p.shape[1] == self.state_space.dim:
            pass
        elif p.shape != (self.num_particles, self.state_space.dim):
            raise EstimationError(
                f"set_belief: particles must be {(self.num_particles, self.state_space.dim)}"
            )
        w, lse = normalize(np.asarray(log_weights, dtype=np.float64))
        if not np.isfinite(lse):
            w = np.full(p.shape[0], 1.0 / p.shape[0])
        lw = np.log(np.maximum(w, np.finfo(float).tiny))
        if not self._use_compiled:
            self._particles = p.copy()
            self._log_weights = lw
            return
        cs = self._cstate
        cs["P"][:3] = p.T
        cs["P"][3] = np.cos(p[:, 2])
        cs["P"][4] = np.sin(p[:, 2])
        cs["lw"][:] = lw
        cs["uniform"] = False
        cs["lw_off"] = 0.0

    def _after_degenerate(self) -> None:
        """Called after a step whose every log-weight was -inf/NaN (both paths), once the
        update was dropped. Without a recovery strategy the previous weights stay; with one the
        particles are re-spread and weighted with that step's rows (``_last_rows``)."""
        if self.recovery is None:
            return
        particles, lw = self.belief()
        w, _ = normalize(lw)
        new, new_lw, _ = self.recovery.degenerate(
            particles, w, self._last_rows, self.measurement, self.state_space, self._rng
        )
        self.set_belief(new, new_lw)

    # -- Estimator interface -----------------------------------------------------------------

    def reset(self, prior: Prior, rng: np.random.Generator) -> None:
        n = self.num_particles
        if self.kld is not None and prior.kind == "unknown":
            n = self.kld.max_particles
        self._rng = rng
        if self.recovery is not None:
            self.recovery.reset()
        if self.resetting is not None:
            self.resetting.start(prior.kind == "unknown")
        particles = self.state_space.lift_poses(prior.sample_poses(n, rng))
        self._last_weights = np.full(n, 1.0 / n)
        if not self._use_compiled:
            self._particles = particles
            self._log_weights = np.full(n, -np.log(n))
            return
        from estimators import _kernels as K

        p = np.empty((5, n))
        p[:3] = particles.T
        p[3] = np.cos(particles[:, 2])
        p[4] = np.sin(particles[:, 2])
        n_chunks = (n + K.CHUNK - 1) // K.CHUNK
        self._cstate = {
            "P": p,
            "Q": np.empty_like(p),
            "lw": np.empty(n),
            "cand": np.empty(n),
            "uniform": True,
            "lw_off": 0.0,
            "streams": K.new_streams(rng, n_chunks + 1),
        }

    def step(self, dt: float, control: FloatArray, measurement: FloatArray) -> StepOutput:
        if self._use_compiled:
            return self._step_compiled(dt, control, measurement)
        proposed = None
        if self.proposal is not None and len(measurement):
            proposed = self.proposal.propose(
                self._particles, control, dt, measurement, self.motion, self.measurement, self._rng
            )
        correction: FloatArray | float = 0.0
        templates = None
        if proposed is None:
            self._particles = self.motion.sample(self._particles, control, dt, self._rng)
        else:
            if self.resetting is not None and self.resetting.active:
                templates = self.motion.sample(self._particles, control, dt, self._rng)
            self._particles, correction = proposed
        n = len(self._particles)
        updated = recovered = False
        log_lik = float("nan")
        if len(measurement):
            ll = self.measurement.log_likelihood(measurement, self._particles) + correction
            if self.resetting is not None:
                self._particles, ll, action = self.resetting.before_update(
                    self._particles,
                    self._log_weights,
                    ll,
                    measurement,
                    self.measurement,
                    self.state_space,
                    self._rng,
                    templates,
                )
                # A reset repairs a lost belief (counted in ``recoveries``); the
                # initialisation from the first measurement is part of the start.
                recovered = action == "reset"
            candidate = self._log_weights + ll
            w, lse = normalize(candidate)
            if (
                np.isfinite(lse)
                and self.tempering is not None
                and self.tempering.needed(self._log_weights, ll)
            ):
                w, lse = self._tempered_update(ll, measurement)
            if np.isfinite(lse):
                self._log_weights = np.log(np.maximum(w, np.finfo(float).tiny))
                updated = True
                log_lik = lse
            else:
                # Degenerate weights: drop the update (see _after_degenerate).
                recovered = True
                w, _ = normalize(self._log_weights)
        else:
            w, _ = normalize(self._log_weights)
        self._last_weights = w
        sample_size = ess(w)
        estimate = self.extractor(self._particles, w, self.state_space)
        cov = self.state_space.weighted_cov(
            self._particles, w, self.state_space.weighted_mean(self._particles, w)
        )
        resampled = False
        if updated and (
            self.resample_threshold is None or sample_size < self.resample_threshold * n
        ):
            self._resample(w, cov)
            resampled = True
            if self.regularisation is not None:
                cov = self.regularisation.inflate(cov, len(self._particles), self.state_space)
        if self.recovery is not None and updated:
            self._particles, injected = self.recovery.after_update(
                self._particles, log_lik, resampled, estimate, self.state_space, self._rng
            )
            recovered = recovered or injected
        if recovered and not updated:
            self._last_rows = measurement
            self._after_degenerate()
        return StepOutput(
            mean=estimate,
            cov=cov,
            ess=sample_size,
            resampled=resampled,
            updated=updated,
            log_likelihood=log_lik,
            recovered=recovered,
            particle_count=len(self._particles),
        )

    def _resample(self, weights: FloatArray, cov: FloatArray) -> None:
        """Resample (KLD-sampling's adaptive count if set), then roughen (if set) with the
        kernel of the pre-resampling covariance ``cov``; weights become uniform."""
        if self.kld is not None:
            self._particles = self.kld.resample(
                self._rng, self._particles, weights, self.state_space
            )
        else:
            ancestors = self.resampler(self._rng, weights, len(self._particles))
            self._particles = self._particles[ancestors]
        if self.regularisation is not None:
            self._particles = self.regularisation.jitter(
                self._particles, cov, self.state_space, self._rng
            )
        m = len(self._particles)
        self._log_weights = np.full(m, -np.log(m))

    def _tempered_update(self, log_lik: FloatArray, rows: FloatArray) -> tuple[FloatArray, float]:
        """Progressive correction (:mod:`estimators.tempering`): the likelihood in stages,
        resampling and roughening between them. Returns the final normalised weights and the
        summed stage log-normalisers (``-inf`` if a stage degenerates)."""
        assert self.tempering is not None
        # Between stages the kernel shrinks towards the mean (Liu-West), so the moves keep the
        # intermediate cloud's covariance instead of widening it before the next stage.
        scale = 1.0 if self.regularisation is None else self.regularisation.scale
        dims = None if self.regularisation is None else self.regularisation.dims
        kernel = Regularisation(scale=scale, dims=dims, shrink=True)
        n = len(self._particles)
        target = self.tempering.ess_fraction * n
        lw, ll = self._log_weights, log_lik
        remaining, total = 1.0, 0.0
        for stage in range(self.tempering.max_stages):
            last = stage == self.tempering.max_stages - 1
            a = remaining if last else next_exponent(lw, ll, remaining, target)
            w, lse = normalize(lw + a * ll)
            if not np.isfinite(lse):
                return w, -np.inf
            total += lse - float(np.log(np.sum(np.exp(lw - lw.max())))) - float(lw.max())
            remaining -= a
            if remaining <= 1e-12 or last:
                return w, total
            cov = self.state_space.weighted_cov(
                self._particles, w, self.state_space.weighted_mean(self._particles, w)
            )
            ancestors = self.resampler(self._rng, w, n)
            self._particles = kernel.jitter(
                self._particles[ancestors], cov, self.state_space, self._rng
            )
            lw = np.full(n, -np.log(n))
            ll = self.measurement.log_likelihood(rows, self._particles)
        return w, total  # pragma: no cover (the last stage returns)

    def snapshot(self) -> Snapshot:
        if self._use_compiled:
            return Snapshot(particles=self.particles, weights=np.exp(self._compiled_log_weights()))
        return Snapshot(particles=self._particles.copy(), weights=np.exp(self._log_weights))

    # -- the compiled path -------------------------------------------------------------------

    def _compiled_log_weights(self) -> FloatArray:
        cs = self._cstate
        n = self.num_particles
        if cs["uniform"]:
            return np.full(n, -np.log(n))
        lw = np.maximum(cs["lw"] - cs["lw_off"], np.log(np.finfo(float).tiny))
        return np.asarray(lw)

    def _run_kernel(
        self,
        yaws: FloatArray,
        dts: FloatArray,
        row_data: FloatArray,
        row_start: np.ndarray,
        k0: int,
        k1: int,
        out: dict[str, np.ndarray],
    ) -> int:
        """Steps ``k0 .. k1-1`` in one compiled call; returns the next step to run."""
        from estimators import _kernels as K

        cs = self._cstate
        mot = self.motion
        meas = self.measurement
        assert isinstance(mot, SeedMotion) and isinstance(meas, SeedPylonMeasurement)
        n = self.num_particles
        ext = compiled_extractor(self.extractor)
        assert ext is not None
        ext_name, ext_opts = ext
        k, cs["P"], cs["Q"], cs["lw"], cs["cand"], cs["uniform"], cs["lw_off"] = K.episode(
            cs["P"],
            cs["Q"],
            cs["lw"],
            cs["cand"],
            cs["uniform"],
            float(cs["lw_off"]),
            cs["streams"],
            yaws,
            dts,
            row_data,
            row_start,
            k0,
            k1,
            2.0 * float(mot.mean_speed),
            float(mot.sigma_yaw),
            float(meas.landmark[0]),
            float(meas.landmark[1]),
            float(meas.sigma),
            K.RESAMPLER_CODES[COMPILED_RESAMPLERS[self.resampler]],
            K.EXTRACTOR_CODES[ext_name],
            0.0 if self.resample_threshold is None else float(self.resample_threshold),
            n >= K.PARALLEL_MIN,
            out["means"],
            out["covs"],
            out["ess"],
            out["ll"],
            out["flags"],
            True,
            float(ext_opts.get("radius", extraction.DEFAULT_RADIUS)),
            int(ext_opts.get("candidates", extraction.DEFAULT_CANDIDATES)),
        )
        return int(k)

    @staticmethod
    def _outputs(n_steps: int) -> dict[str, np.ndarray]:
        return {
            "means": np.full((n_steps, 3), np.nan),
            "covs": np.full((n_steps, 3, 3), np.nan),
            "ess": np.full(n_steps, np.nan),
            "ll": np.full(n_steps, np.nan),
            "flags": np.zeros(n_steps, dtype=np.int64),
        }

    def _step_compiled(self, dt: float, control: FloatArray, measurement: FloatArray) -> StepOutput:
        rows = np.asarray(measurement, dtype=np.float64)
        rows = rows.reshape(-1, 2) if rows.ndim < 2 else rows
        rows = np.ascontiguousarray(rows[:, :2])
        out = self._outputs(1)
        self._run_kernel(
            np.array([float(control[CONTROL_YAW])]),
            np.array([float(dt)]),
            rows,
            np.array([0, rows.shape[0]], dtype=np.int64),
            0,
            1,
            out,
        )
        flags = int(out["flags"][0])
        if flags & _FLAG_RECOVERED:
            self._last_rows = rows
            self._after_degenerate()
        return StepOutput(
            mean=out["means"][0],
            cov=out["covs"][0],
            ess=float(out["ess"][0]),
            resampled=bool(flags & _FLAG_RESAMPLED),
            updated=bool(flags & _FLAG_UPDATED),
            log_likelihood=float(out["ll"][0]),
            recovered=bool(flags & _FLAG_RECOVERED),
        )

    def run_episode(
        self,
        *,
        dt: FloatArray,
        controls: Sequence[FloatArray] | FloatArray,
        rows: Sequence[FloatArray],
        snapshot_every: int = 50,
        progress: Callable[[int], None] | None = None,
    ) -> EpisodeArrays | None:
        """All steps in as few compiled calls as possible (after :meth:`reset`).

        Returns the per-step arrays of :func:`estimators.run.run_filter` (snapshots after the
        same steps), or ``None`` when this filter runs on the numpy path (the caller then
        steps it one step at a time). ``rows`` are the cleaned ``(K, r)`` measurement rows.
        The kernel returns at each snapshot step and after each degenerate step (so
        :meth:`_after_degenerate` runs); ``step_time`` spreads each call's time evenly over
        its steps.
        """
        if not self._use_compiled:
            return None
        n_steps = len(dt)
        try:
            ctrl = np.asarray(controls, dtype=np.float64)
        except ValueError:
            return None
        if ctrl.ndim != 2 or ctrl.shape[0] != n_steps:
            return None
        t_prep = time.perf_counter()
        yaws = np.ascontiguousarray(ctrl[:, CONTROL_YAW])
        dts = np.ascontiguousarray(np.asarray(dt, dtype=np.float64))
        counts = np.array([len(r) for r in rows], dtype=np.int64)
        row_start = np.zeros(n_steps + 1, dtype=np.int64)
        np.cumsum(counts, out=row_start[1:])
        nonempty = [np.asarray(r, dtype=np.float64)[:, :2] for r in rows if len(r)]
        row_data = np.ascontiguousarray(np.concatenate(nonempty)) if nonempty else np.zeros((0, 2))
        out = self._outputs(n_steps)
        step_time = np.zeros(n_steps)
        snapshots: dict[int, Snapshot] = {}
        k = 0
        prep = time.perf_counter() - t_prep
        while k < n_steps:
            if snapshot_every > 0:
                nxt = min(((k // snapshot_every) + 1) * snapshot_every, n_steps - 1)
                k1 = k + 1 if k % snapshot_every == 0 else nxt + 1
                k1 = min(k1, n_steps)
            else:
                k1 = n_steps
            t0 = time.perf_counter()
            k_next = self._run_kernel(yaws, dts, row_data, row_start, k, k1, out)
            if out["flags"][k_next - 1] & _FLAG_RECOVERED:
                self._last_rows = np.asarray(rows[k_next - 1], dtype=np.float64)
                self._after_degenerate()
            step_time[k:k_next] = (time.perf_counter() - t0 + prep) / (k_next - k)
            prep = 0.0
            last = k_next - 1
            if snapshot_every > 0 and (last % snapshot_every == 0 or last == n_steps - 1):
                snapshots[last] = self.snapshot()
            if progress is not None:
                for j in range(k, k_next):
                    progress(j)
            k = k_next
        flags = out["flags"]
        return EpisodeArrays(
            means=out["means"],
            covs=out["covs"],
            ess=out["ess"],
            log_likelihood=out["ll"],
            resampled=(flags & _FLAG_RESAMPLED) != 0,
            updated=(flags & _FLAG_UPDATED) != 0,
            recovered=(flags & _FLAG_RECOVERED) != 0,
            step_time=step_time,
            snapshots=snapshots,
        )
