"""Recovery of a degenerate or lost particle belief (a small strategy the PF calls).

Recommended import: ``from estimators.recovery import Recovery, Region``.

Two failure modes, two mechanisms, both optional and both counted (the step's ``recovered``
flag, summed into ``recoveries`` in ``metrics.json``):

* **Degenerate weights**: every log-weight of an update is ``-inf`` or NaN (a measurement far
  from every particle under a likelihood with bounded support, a wrong landmark, a NaN from a
  model). ``on_degenerate="keep"`` drops the update and keeps the old weights (the behaviour of
  a PF without recovery). ``on_degenerate="respread"`` re-draws the particles: a fraction
  ``uniform_fraction`` uniformly over the configuration space (the :class:`Region`), the rest
  around the current estimate with standard deviations ``spread = (sx, sy, syaw)``; the new
  particles are then weighted with this step's measurement (if that is still degenerate, they
  keep uniform weights and the update is dropped).
* **A lost filter** (a kidnapped robot): the measurements stay finite but become much less
  likely than they used to be. ``inject=True`` is a log-scale variant of *augmented MCL*
  (Thrun, Burgard & Fox, *Probabilistic Robotics*, Table 8.3): a short- and a long-term
  exponential average of the update's predictive log-likelihood, ``ll_fast`` and ``ll_slow``
  (rates ``alpha_fast > alpha_slow``); while ``ll_slow - ll_fast > min_drop`` (nats), after
  each resampling every particle is replaced by a random pose from the region with probability
  ``inject_fraction``. Table 8.3 averages raw likelihoods and injects with probability
  ``1 - w_fast / w_slow``; with the seed's sharp lidar likelihood the raw averages are
  dominated by the best steps, and that rule injected on most steps of a normal run (pre-kidnap
  ATE RMSE 0.6-1.5 m instead of 0.15-0.25 m, 300-1000 particles, 6 seeds), while restarting
  the averages after each injection (ROS ``amcl``) stopped injecting before the robot was
  found. On the log scale a normal run's drop stays below about 10 nats (27 at worst for 100
  particles from an unknown start) and a 2.5 m kidnap drops it by about 200.

Random poses over the region: positions uniform over the box; yaw the current estimate's plus
``N(0, spread[2]^2)`` (the compass makes the yaw the best-known part of the pose; this mirrors
``start=unknown``); other state dimensions copied from randomly chosen current particles.
All randomness comes from the PF's generator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from estimators.base import FloatArray
from estimators.weights import normalize
from models.base import MeasurementModel, StateSpace
from models.errors import EstimationError
from models.frames import wrap_angle


@dataclass(frozen=True, kw_only=True)
class Region:
    """The configuration space random particles are drawn from: a position box."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float

    def __post_init__(self) -> None:
        vals = (self.xmin, self.xmax, self.ymin, self.ymax)
        if not all(np.isfinite(vals)) or not (self.xmax > self.xmin and self.ymax > self.ymin):
            raise EstimationError(f"recovery region must be a non-empty box, got {vals}")

    @classmethod
    def around(cls, points: FloatArray, margin: float) -> Region:
        """The bounding box of ``(P, 2)`` points plus ``margin`` (m) on every side."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        lo, hi = p.min(axis=0) - margin, p.max(axis=0) + margin
        return cls(xmin=float(lo[0]), xmax=float(hi[0]), ymin=float(lo[1]), ymax=float(hi[1]))


@dataclass(kw_only=True)
class Recovery:
    """Recovery strategy of the particle filter (see the module docstring).

    Parameters
    ----------
    region : Region
        Where random particles go.
    on_degenerate : "keep" or "respread"
        What to do when every log-weight of an update is ``-inf``/NaN.
    spread : (float, float, float)
        Standard deviations (m, m, rad) of the re-spread around the estimate.
    uniform_fraction : float
        Fraction of a re-spread drawn uniformly over the region, in [0, 1].
    inject : bool
        Augmented MCL injection of random particles when the likelihood drops.
    alpha_slow, alpha_fast : float
        Rates of the long- and short-term log-likelihood averages,
        ``0 < alpha_slow < alpha_fast <= 1``.
    min_drop : float
        Drop ``ll_slow - ll_fast`` (nats) above which particles are injected (> 0).
    inject_fraction : float
        Probability that a particle is replaced at a resampling while the drop lasts, (0, 1].
    """

    region: Region
    on_degenerate: Literal["keep", "respread"] = "respread"
    spread: tuple[float, float, float] = (0.5, 0.5, 0.1)
    uniform_fraction: float = 0.1
    inject: bool = False
    alpha_slow: float = 0.01
    alpha_fast: float = 0.1
    min_drop: float = 20.0
    inject_fraction: float = 0.1
    _ll_slow: float = field(init=False, default=float("nan"), repr=False)
    _ll_fast: float = field(init=False, default=float("nan"), repr=False)

    def __post_init__(self) -> None:
        if self.on_degenerate not in ("keep", "respread"):
            raise EstimationError(
                f"recovery.on_degenerate must be 'keep' or 'respread', got {self.on_degenerate!r}"
            )
        spread = tuple(float(s) for s in self.spread)
        if len(spread) != 3 or not all(np.isfinite(spread)) or min(spread) < 0:
            raise EstimationError(f"recovery.spread must be three numbers >= 0, got {self.spread}")
        self.spread = (spread[0], spread[1], spread[2])
        if not 0 <= self.uniform_fraction <= 1:
            raise EstimationError(
                f"recovery.uniform_fraction must be in [0, 1], got {self.uniform_fraction}"
            )
        if not 0 < self.alpha_slow < self.alpha_fast <= 1:
            raise EstimationError(
                "recovery: need 0 < alpha_slow < alpha_fast <= 1, got "
                f"alpha_slow={self.alpha_slow}, alpha_fast={self.alpha_fast}"
            )
        if not (np.isfinite(self.min_drop) and self.min_drop > 0):
            raise EstimationError(f"recovery.min_drop must be > 0 nats, got {self.min_drop}")
        if not 0 < self.inject_fraction <= 1:
            raise EstimationError(
                f"recovery.inject_fraction must be in (0, 1], got {self.inject_fraction}"
            )

    def reset(self) -> None:
        """Forget the likelihood averages (called by the PF's ``reset``)."""
        self._ll_slow = self._ll_fast = float("nan")

    @property
    def drop(self) -> float:
        """``ll_slow - ll_fast`` (nats): how much less likely recent measurements are; NaN
        before the first update."""
        return self._ll_slow - self._ll_fast

    def random_states(
        self,
        n: int,
        particles: FloatArray,
        estimate: FloatArray,
        state_space: StateSpace,
        rng: np.random.Generator,
    ) -> FloatArray:
        """``n`` random states over the region (yaw near the estimate's, see the module)."""
        ix, iy, iyaw = state_space.pose_indices
        out = np.array(particles[rng.integers(0, len(particles), size=n)], dtype=np.float64)
        r = self.region
        out[:, ix] = rng.uniform(r.xmin, r.xmax, size=n)
        out[:, iy] = rng.uniform(r.ymin, r.ymax, size=n)
        out[:, iyaw] = wrap_angle(estimate[iyaw] + self.spread[2] * rng.standard_normal(n))
        return out

    def degenerate(
        self,
        particles: FloatArray,
        weights: FloatArray,
        rows: FloatArray,
        measurement: MeasurementModel,
        state_space: StateSpace,
        rng: np.random.Generator,
    ) -> tuple[FloatArray, FloatArray, bool]:
        """Repair a degenerate update: ``(particles, normalised log-weights, updated)``.

        ``weights`` are the normalised weights before the failed update; ``rows`` the step's
        measurement rows.
        """
        n = len(particles)
        if self.on_degenerate == "keep":
            return particles, np.log(np.maximum(weights, np.finfo(float).tiny)), False
        estimate = state_space.weighted_mean(particles, weights)
        n_uniform = round(self.uniform_fraction * n)
        near = particles[rng.choice(n, size=n - n_uniform, p=weights)].copy()
        ix, iy, iyaw = state_space.pose_indices
        near[:, ix] = estimate[ix] + self.spread[0] * rng.standard_normal(n - n_uniform)
        near[:, iy] = estimate[iy] + self.spread[1] * rng.standard_normal(n - n_uniform)
        near[:, iyaw] = wrap_angle(
            estimate[iyaw] + self.spread[2] * rng.standard_normal(n - n_uniform)
        )
        far = self.random_states(n_uniform, particles, estimate, state_space, rng)
        new = np.concatenate([near, far])
        w, lse = normalize(measurement.log_likelihood(rows, new))
        if not np.isfinite(lse):
            return new, np.full(n, -np.log(n)), False
        return new, np.log(np.maximum(w, np.finfo(float).tiny)), True

    def after_update(
        self,
        particles: FloatArray,
        log_likelihood: float,
        resampled: bool,
        estimate: FloatArray,
        state_space: StateSpace,
        rng: np.random.Generator,
    ) -> tuple[FloatArray, bool]:
        """Augmented MCL after an update: ``(particles, whether random particles were injected)``.

        ``log_likelihood`` is the update's predictive log-likelihood (NaN: not a normal update;
        the averages are left alone). Particles are only replaced right after a resampling
        (when every weight is ``1/N``).
        """
        if not self.inject or not np.isfinite(log_likelihood):
            return particles, False
        ll = float(log_likelihood)
        if np.isfinite(self._ll_slow):
            self._ll_slow += self.alpha_slow * (ll - self._ll_slow)
            self._ll_fast += self.alpha_fast * (ll - self._ll_fast)
        else:
            self._ll_slow = self._ll_fast = ll
        if not resampled or not self.drop > self.min_drop:
            return particles, False
        replace = rng.random(len(particles)) < self.inject_fraction
        if not replace.any():
            return particles, False
        out = particles.copy()
        out[replace] = self.random_states(int(replace.sum()), particles, estimate, state_space, rng)
        return out, True
