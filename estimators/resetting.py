"""Measurement-driven initialisation and sensor resetting of a particle cloud.

Recommended import: ``from estimators.resetting import Resetting``.

A likelihood of a few centimetres cannot be found by a cloud spread over a 12 m box (the
particle nearest to the truth is tens of centimetres away, so one update puts all the weight on
a wrong particle), nor by a cloud that has lost the robot. Sensor resetting (Lenser and
Veloso, "Sensor resetting localization for poorly modelled mobile robots", ICRA 2000; the
mixture proposal of Mixture-/augmented MCL, Thrun, Fox, Burgard and Dellaert 2001) draws
particles from the measurement itself. Measurement models that can do so offer
``invert(rows, states, rng)`` (:class:`models.base.InvertibleMeasurement`): the pylon models
put each state at ``landmark - (the lidar reading rotated by the state's yaw)`` with the
reading's noise; range-bearing puts it on the circle of the landmark row, given its heading.

Two mechanisms, both just before a measurement update (the drawn particles are then weighted
with the same update like every other particle):

* **Initialisation** (``init_fraction > 0``, an unknown start only): at the first step with a
  measurement, that fraction of the particles (chosen at random) is replaced by states drawn
  from the measurement, their headings (and other dimensions) those of the prior's particles
  (the first compass reading, or uniform headings without a compass).
* **Resetting** (``reset=True``): at every update, ``probe`` states are drawn from the
  measurement (templates drawn from the cloud by weight, headings spread by ``heading_std``)
  and the measurement's log-likelihood under them (``log mean p(z | probe)``) is compared
  with the cloud's predictive log-likelihood (``log sum w p(z | x)``). When the probe explains
  the data better by more than ``threshold`` nats, the cloud is inconsistent with the
  measurement, and ``reset_fraction`` of its particles are replaced by states drawn from the
  measurement. A converged, consistent cloud loses a few nats against the probe; a lost one
  hundreds, so the threshold separates the two.
* **Averaged trigger** (``average_drop``, with ``reset=True``): a cloud that has drifted off
  the data by a few centimetres loses only a few nats per reading, too few for the per-step
  threshold, but it loses them at every reading. As in augmented MCL (Thrun, Burgard and Fox,
  *Probabilistic Robotics*, 2005, table 8.3) a short-term and a long-term average of the
  evidence are kept, here of the probe's advantage ``gap = probe fit - cloud fit`` (nats; the
  probe removes what the plain likelihood average would confuse with inconsistency: how
  informative each measurement is, or how many rows it has). The short-term average follows
  ``alpha_fast``, the long-term one ``alpha_slow`` and learns the gap of a consistent cloud:
  a reading that fires either trigger stays out of it, and until ``1 / alpha`` readings are
  in, each average is the plain mean (so the first readings do not linger in it). When the
  short-term average exceeds the long-term one by more than ``average_drop`` nats the cloud
  is reset as above, and the short-term average restarts from the long-term one (so one
  drift gives one reset, and another only if the gap stays high). A single reading that no
  state explains (an outlier) moves the short-term average by ``alpha_fast`` of its gap
  only, so it resets the cloud only if it also passes the per-step ``threshold``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from estimators.base import FloatArray
from estimators.weights import log_sum_exp, normalize
from models.base import InvertibleMeasurement, MeasurementModel, StateSpace
from models.errors import EstimationError
from models.frames import wrap_angle


def can_invert(measurement: object) -> bool:
    """Whether ``measurement`` offers ``invert`` (:class:`models.base.InvertibleMeasurement`)."""
    return callable(getattr(measurement, "invert", None))


@dataclass(kw_only=True)
class Resetting:
    """Sensor resetting settings and state (see the module docstring).

    Parameters
    ----------
    init_fraction : float
        Fraction of the particles drawn from the first measurement after an unknown start, in
        [0, 1] (0: off).
    reset : bool
        Reset when the cloud is inconsistent with a measurement.
    reset_fraction : float
        Fraction of the particles replaced at a reset, in (0, 1].
    threshold : float
        Nats by which the probe must explain the measurement better than the cloud (> 0).
    probe : int
        States drawn from the measurement for the test (>= 1).
    heading_std : float
        Standard deviation (rad) added to the headings of the states drawn at a reset (>= 0).
    average_drop : float or None
        Nats by which the short-term average of the probe's advantage must exceed the
        long-term one to reset (> 0); ``None``: only the per-step ``threshold``.
    alpha_fast, alpha_slow : float
        Smoothing factors of the short- and long-term averages, ``0 < alpha_slow <
        alpha_fast <= 1``.
    """

    init_fraction: float = 0.0
    reset: bool = False
    reset_fraction: float = 0.1
    threshold: float = 20.0
    probe: int = 100
    heading_std: float = 0.0
    average_drop: float | None = None
    alpha_fast: float = 0.1
    alpha_slow: float = 0.01
    _pending_init: bool = field(init=False, default=False, repr=False)
    _fast: float = field(init=False, default=math.nan, repr=False)
    _slow: float = field(init=False, default=math.nan, repr=False)
    _count: int = field(init=False, default=0, repr=False)

    def __post_init__(self) -> None:
        if not 0 <= self.init_fraction <= 1:
            raise EstimationError(
                f"resetting.init_fraction must be in [0, 1], got {self.init_fraction}"
            )
        if not 0 < self.reset_fraction <= 1:
            raise EstimationError(
                f"resetting.reset_fraction must be in (0, 1], got {self.reset_fraction}"
            )
        if not (math.isfinite(self.threshold) and self.threshold > 0):
            raise EstimationError(f"resetting.threshold must be > 0 nats, got {self.threshold}")
        if not isinstance(self.probe, int) or self.probe < 1:
            raise EstimationError(f"resetting.probe must be an integer >= 1, got {self.probe!r}")
        if not (math.isfinite(self.heading_std) and self.heading_std >= 0):
            raise EstimationError(f"resetting.heading_std must be >= 0 rad, got {self.heading_std}")
        if self.average_drop is not None and not (
            math.isfinite(self.average_drop) and self.average_drop > 0
        ):
            raise EstimationError(
                f"resetting.average_drop must be > 0 nats or null, got {self.average_drop}"
            )
        if not 0 < self.alpha_slow < self.alpha_fast <= 1:
            raise EstimationError(
                "resetting: need 0 < alpha_slow < alpha_fast <= 1, got "
                f"alpha_slow={self.alpha_slow}, alpha_fast={self.alpha_fast}"
            )

    @property
    def active(self) -> bool:
        """Whether any mechanism is on."""
        return self.init_fraction > 0 or self.reset

    def start(self, unknown_start: bool) -> None:
        """Arm the initialisation for an unknown start and forget the averages (called by the
        PF's ``reset``)."""
        self._pending_init = unknown_start and self.init_fraction > 0
        self._fast = self._slow = math.nan
        self._count = 0

    def _drifting(self, gap: float) -> bool:
        """Update the averages with this update's ``gap``; whether the averaged trigger fires.

        Both start at the first gap and take the ``k``-th with weight ``max(alpha, 1 / k)``
        (plain means until ``1 / alpha`` gaps are in, so the first gaps do not linger in the
        long-term average for ``1 / alpha_slow`` updates, and the two agree until the
        short-term one has ``1 / alpha_fast`` gaps). A gap that fires the trigger does not
        enter the long-term average, and the short-term one restarts from it.
        """
        if self.average_drop is None or not math.isfinite(gap):
            return False
        self._count += 1
        if self._count == 1:
            self._fast = self._slow = gap
            return False
        fast = self._fast + max(self.alpha_fast, 1.0 / self._count) * (gap - self._fast)
        slow = self._slow + max(self.alpha_slow, 1.0 / self._count) * (gap - self._slow)
        if fast - slow > self.average_drop:
            self._fast = self._slow
            return True
        self._fast, self._slow = fast, slow
        return False

    def _draw(
        self,
        rows: FloatArray,
        templates: FloatArray,
        measurement: InvertibleMeasurement,
        state_space: StateSpace,
        rng: np.random.Generator,
    ) -> FloatArray:
        t = np.array(templates, dtype=np.float64)
        if self.heading_std > 0:
            iyaw = state_space.pose_indices[2]
            t[:, iyaw] = wrap_angle(t[:, iyaw] + self.heading_std * rng.standard_normal(len(t)))
        return measurement.invert(rows, t, rng)

    def before_update(
        self,
        particles: FloatArray,
        log_weights: FloatArray,
        log_lik: FloatArray,
        rows: FloatArray,
        measurement: MeasurementModel,
        state_space: StateSpace,
        rng: np.random.Generator,
        templates: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray, str | None]:
        """``(particles, log-likelihoods of the rows at them, what was done)``: ``"init"``,
        ``"reset"`` or ``None`` (nothing replaced).

        ``log_lik`` is ``measurement.log_likelihood(rows, particles)`` (the PF computes it
        anyway); the returned one is recomputed only at the replaced particles. ``templates``
        (same shape as ``particles``, default: the particles) are the states whose headings
        and other dimensions the drawn states take: a PF whose proposal already moved its
        particles towards the measurement passes motion-model draws, so a lost cloud's
        headings, bent to explain the reading from the wrong place, are not reused.
        """
        base = particles if templates is None else templates
        if not can_invert(measurement) or len(rows) == 0:
            return particles, log_lik, None
        inv: InvertibleMeasurement = measurement  # type: ignore[assignment]
        n = len(particles)
        initialising = self._pending_init
        if initialising:
            self._pending_init = False
            count = round(self.init_fraction * n)
            idx = rng.choice(n, size=count, replace=False) if count < n else np.arange(n)
        elif self.reset:
            w, lse = normalize(log_weights)
            if not np.isfinite(lse):
                return particles, log_lik, None
            picked = base[rng.choice(n, size=self.probe, p=w)]
            probe = self._draw(rows, picked, inv, state_space, rng)
            ll_probe = measurement.log_likelihood(rows, probe)
            probe_fit = log_sum_exp(ll_probe) - math.log(self.probe)
            cloud_fit = log_sum_exp(np.log(np.maximum(w, 1e-300)) + log_lik)
            gap = probe_fit - cloud_fit
            if gap > self.threshold:
                # A lost cloud: reset now; the reading says nothing about a consistent
                # cloud's gap, so it stays out of the averages (the short one restarts).
                self._fast = self._slow
            elif not self._drifting(gap):
                return particles, log_lik, None
            out, ll = self.replace(particles, log_lik, rows, measurement, state_space, rng, base)
            return out, ll, "reset"
        else:
            return particles, log_lik, None
        if len(idx) == 0:
            return particles, log_lik, None
        out = np.array(particles, dtype=np.float64)
        ll = np.array(log_lik, dtype=np.float64)
        out[idx] = inv.invert(rows, base[idx], rng)
        ll[idx] = measurement.log_likelihood(rows, out[idx])
        return out, ll, "init"

    def replace(
        self,
        particles: FloatArray,
        log_lik: FloatArray,
        rows: FloatArray,
        measurement: MeasurementModel,
        state_space: StateSpace,
        rng: np.random.Generator,
        templates: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """A reset: ``reset_fraction`` of the particles (chosen at random) replaced by states
        drawn from the rows (headings from ``templates``, default the particles, spread by
        ``heading_std``); returns the particles and the rows' log-likelihoods at them."""
        inv: InvertibleMeasurement = measurement  # type: ignore[assignment]
        base = particles if templates is None else templates
        n = len(particles)
        count = max(1, round(self.reset_fraction * n))
        idx = rng.choice(n, size=count, replace=False)
        out = np.array(particles, dtype=np.float64)
        ll = np.array(log_lik, dtype=np.float64)
        out[idx] = self._draw(rows, base[idx], inv, state_space, rng)
        ll[idx] = measurement.log_likelihood(rows, out[idx])
        return out, ll
