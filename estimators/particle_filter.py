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
then re-spreads and re-weights the particles (:meth:`ParticleFilter._after_degenerate`); with
injection (augmented MCL) it also replaces particles after resampling.

The numpy path
--------------
This class is the numpy path: it calls the models' :meth:`~models.base.MotionModel.sample` and
:meth:`~models.base.MeasurementModel.log_likelihood` and the resampler/extractor callables, so
any user-written model or part works. The compiled (numba) path for parts that have kernels is
:class:`estimators.compiled.filter.CompiledParticleFilter`, with the same behaviour;
:func:`estimators.compiled.make_particle_filter` (what ``estimator=pf`` builds) picks one of
the two.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from estimators.base import FloatArray, Prior, Snapshot, StepOutput, check_particle_settings
from estimators.extraction import Extractor, max_weight
from estimators.kld import KLDSampling
from estimators.proposal import LinearisedProposal
from estimators.recovery import Recovery
from estimators.regularisation import Regularisation
from estimators.resampling import Resampler, multinomial
from estimators.resetting import Resetting, can_invert
from estimators.tempering import Tempering, next_exponent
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
    compiled : False
        Accepted for the factory's signature; this class is the numpy path (the compiled one
        is :func:`estimators.compiled.make_particle_filter`).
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
    All default to off, which is the report's filter. The compiled path runs regularisation
    (without ``shrink``), resetting (resets with the pylon models), KLD-sampling, tempering
    and the proposal (with the speed-state motion and the pylon models) too
    (:func:`estimators.compiled.make_particle_filter`).
    """

    motion: MotionModel
    measurement: MeasurementModel
    num_particles: int
    resampler: Resampler = multinomial
    extractor: Extractor = max_weight
    resample_threshold: float | None = None
    compiled: bool = False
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
    _last_rows: FloatArray = field(init=False, repr=False, default_factory=lambda: np.zeros((0, 2)))

    def __post_init__(self) -> None:
        check_particle_settings(self.num_particles, self.resample_threshold)
        if self.compiled is not False:
            raise EstimationError(
                "ParticleFilter is the numpy path; estimators.compiled.make_particle_filter"
                f"(compiled=...) picks the compiled one (got compiled={self.compiled!r})"
            )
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

    @property
    def uses_compiled(self) -> bool:
        """Always false: this filter is the numpy path."""
        return False

    @property
    def will_compile(self) -> bool:
        """Always false: nothing to compile."""
        return False

    def prepare(self) -> float:
        """Nothing to compile on the numpy path (0 s)."""
        return 0.0

    @property
    def state_space(self) -> StateSpace:
        return self.motion.state_space

    @property
    def particles(self) -> FloatArray:
        """The ``(N, d)`` particles."""
        return self._particles

    # -- belief access (for recovery strategies) ----------------------------------------------

    def belief(self) -> tuple[FloatArray, FloatArray]:
        """Copies of the particles ``(N, d)`` and their normalised log-weights ``(N,)``."""
        return self._particles.copy(), self._log_weights.copy()

    def set_belief(self, particles: FloatArray, log_weights: FloatArray) -> None:
        """Replace the belief (both paths); log-weights are normalised here."""
        p = np.asarray(particles, dtype=np.float64)
        varying = self.kld is not None
        if varying and p.ndim == 2 and p.shape[0] >= 1 and p.shape[1] == self.state_space.dim:
            pass
        elif p.shape != (self.num_particles, self.state_space.dim):
            raise EstimationError(
                f"set_belief: particles must be {(self.num_particles, self.state_space.dim)}"
            )
        w, lse = normalize(np.asarray(log_weights, dtype=np.float64))
        if not np.isfinite(lse):
            w = np.full(p.shape[0], 1.0 / p.shape[0])
        self._particles = p.copy()
        self._log_weights = np.log(np.maximum(w, np.finfo(float).tiny))

    def _after_degenerate(self) -> None:
        """Called after a step whose every log-weight was -inf/NaN, once the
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
        self._particles = particles
        self._log_weights = np.full(n, -np.log(n))

    def step(self, dt: float, control: FloatArray, measurement: FloatArray) -> StepOutput:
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
        recovered = False
        ll = None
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
        return self._update(ll, measurement, recovered)

    def _update(
        self, ll: FloatArray | None, measurement: FloatArray, recovered: bool
    ) -> StepOutput:
        """The rest of a step once the particles are moved: the update with the rows'
        log-likelihoods ``ll`` at the particles (``None``: no rows), the estimate, resampling
        and the recovery. ``recovered``: the step already repaired the belief (a reset)."""
        n = len(self._particles)
        updated = False
        log_lik = float("nan")
        if ll is not None:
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
        return Snapshot(particles=self._particles.copy(), weights=np.exp(self._log_weights))
