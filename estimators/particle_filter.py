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
divide by zero: without a ``recovery`` strategy the update is dropped and the weights stay as
they were; with one (:mod:`estimators.recovery`) the particles are re-spread and re-weighted,
and augmented MCL may inject random particles after a resampling. Either way ``recovered`` is
set on that step so the run counts it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from estimators.base import FloatArray, Prior, Snapshot, StepOutput
from estimators.extraction import Extractor, max_weight
from estimators.recovery import Recovery
from estimators.resampling import Resampler, multinomial
from estimators.weights import ess, normalize
from models.base import MeasurementModel, MotionModel, StateSpace
from models.errors import EstimationError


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
    recovery : Recovery or None
        What to do with a degenerate or lost belief (:mod:`estimators.recovery`); ``None``:
        drop a degenerate update and keep the weights.
    """

    motion: MotionModel
    measurement: MeasurementModel
    num_particles: int
    resampler: Resampler = multinomial
    extractor: Extractor = max_weight
    resample_threshold: float | None = None
    recovery: Recovery | None = None
    _particles: FloatArray = field(init=False, repr=False)
    _log_weights: FloatArray = field(init=False, repr=False)
    _rng: np.random.Generator = field(init=False, repr=False)
    _last_weights: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.num_particles < 1:
            raise EstimationError(f"particles must be >= 1, got {self.num_particles}")
        if self.resample_threshold is not None and not 0 < self.resample_threshold <= 1:
            raise EstimationError(
                f"resample_threshold must be in (0, 1] or null, got {self.resample_threshold}"
            )

    @property
    def state_space(self) -> StateSpace:
        return self.motion.state_space

    @property
    def particles(self) -> FloatArray:
        return self._particles

    def reset(self, prior: Prior, rng: np.random.Generator) -> None:
        n = self.num_particles
        self._rng = rng
        self._particles = self.state_space.lift_poses(prior.sample_poses(n, rng))
        self._log_weights = np.full(n, -np.log(n))
        self._last_weights = np.full(n, 1.0 / n)
        if self.recovery is not None:
            self.recovery.reset()

    def step(self, dt: float, control: FloatArray, measurement: FloatArray) -> StepOutput:
        n = self.num_particles
        self._particles = self.motion.sample(self._particles, control, dt, self._rng)
        updated = recovered = False
        log_lik = float("nan")
        if len(measurement):
            candidate = self._log_weights + self.measurement.log_likelihood(
                measurement, self._particles
            )
            w, lse = normalize(candidate)
            if np.isfinite(lse):
                self._log_weights = np.log(np.maximum(w, np.finfo(float).tiny))
                updated = True
                log_lik = lse
            else:
                recovered = True
                w, _ = normalize(self._log_weights)
                if self.recovery is not None:
                    self._particles, self._log_weights, updated = self.recovery.degenerate(
                        self._particles,
                        w,
                        measurement,
                        self.measurement,
                        self.state_space,
                        self._rng,
                    )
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
            ancestors = self.resampler(self._rng, w, n)
            self._particles = self._particles[ancestors]
            self._log_weights = np.full(n, -np.log(n))
            resampled = True
        if self.recovery is not None and updated:
            self._particles, injected = self.recovery.after_update(
                self._particles, log_lik, resampled, estimate, self.state_space, self._rng
            )
            recovered = recovered or injected
        return StepOutput(
            mean=estimate,
            cov=cov,
            ess=sample_size,
            resampled=resampled,
            updated=updated,
            log_likelihood=log_lik,
            recovered=recovered,
        )

    def snapshot(self) -> Snapshot:
        return Snapshot(particles=self._particles.copy(), weights=np.exp(self._log_weights))
