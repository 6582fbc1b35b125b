"""KLD-sampling: a particle count that adapts to the spread of the belief.

Recommended import: ``from estimators.kld import KLDSampling, kld_bound``.

Fox ("Adapting the sample size in particle filters through KLD-sampling", IJRR 22(12), 2003)
draws particles until their number bounds, with probability ``1 - delta``, the
Kullback-Leibler divergence between the sample-based and the true (binned) distribution by
``epsilon``. With ``k`` the number of histogram bins occupied so far, the count needed is
(the Wilson-Hilferty approximation of the chi-square quantile)

    n(k) = (k - 1) / (2 epsilon) * (1 - 2 / (9 (k - 1)) + sqrt(2 / (9 (k - 1))) z_{1-delta})^3

Here the draws are the resampling step: ancestors are drawn i.i.d. from the weights in small
batches (multinomial, as in Fox's algorithm), their poses binned on a grid of
``bin_size = (m, m, rad)`` over x, y and yaw, and drawing stops once the count reaches
``max(min_particles, n(k))`` or ``max_particles``. A spread belief (an unknown start) occupies
many bins and keeps many particles; a converged one occupies few and keeps few.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtri

from estimators.base import FloatArray
from models.base import StateSpace
from models.errors import EstimationError


def kld_bound(k: int, epsilon: float, delta: float) -> int:
    """Particles needed for ``k`` occupied bins (the formula of the module docstring)."""
    if k <= 1:
        return 1
    z = float(ndtri(1.0 - delta))
    a = 2.0 / (9.0 * (k - 1))
    return math.ceil((k - 1) / (2.0 * epsilon) * (1.0 - a + math.sqrt(a) * z) ** 3)


@dataclass(frozen=True, kw_only=True)
class KLDSampling:
    """KLD-sampling settings (see the module docstring).

    Parameters
    ----------
    epsilon : float
        KL-divergence bound, > 0 (smaller: more particles).
    delta : float
        Probability the bound may fail, in (0, 1).
    bin_size : (float, float, float)
        Histogram bin widths over x, y (m) and yaw (rad), > 0.
    min_particles, max_particles : int
        Bounds of the count, ``1 <= min_particles <= max_particles``.
    batch : int
        Draws between two bin counts (>= 1).
    """

    epsilon: float = 0.05
    delta: float = 0.01
    bin_size: tuple[float, float, float] = (0.1, 0.1, 0.1)
    min_particles: int = 100
    max_particles: int = 1000
    batch: int = 50

    def __post_init__(self) -> None:
        if not (np.isfinite(self.epsilon) and self.epsilon > 0):
            raise EstimationError(f"kld.epsilon must be > 0, got {self.epsilon}")
        if not 0 < self.delta < 1:
            raise EstimationError(f"kld.delta must be in (0, 1), got {self.delta}")
        bins = tuple(float(b) for b in self.bin_size)
        if len(bins) != 3 or not all(np.isfinite(b) and b > 0 for b in bins):
            raise EstimationError(
                f"kld.bin_size must be three widths > 0 (m, m, rad), got {self.bin_size}"
            )
        object.__setattr__(self, "bin_size", bins)
        if not 1 <= self.min_particles <= self.max_particles:
            raise EstimationError(
                "kld: need 1 <= min_particles <= max_particles, got "
                f"{self.min_particles}, {self.max_particles}"
            )
        if self.batch < 1:
            raise EstimationError(f"kld.batch must be >= 1, got {self.batch}")

    def bins(self, particles: FloatArray, state_space: StateSpace) -> np.ndarray:
        """Integer bin coordinates ``(N, 3)`` of the particles' poses."""
        pose = state_space.pose(particles)
        return np.floor(pose / np.asarray(self.bin_size)).astype(np.int64)

    def resample(
        self,
        rng: np.random.Generator,
        particles: FloatArray,
        weights: FloatArray,
        state_space: StateSpace,
    ) -> FloatArray:
        """Draw ancestors until the KLD bound is met; returns the new ``(M, d)`` particles."""
        cum = np.cumsum(np.asarray(weights, dtype=np.float64))
        cum /= cum[-1]
        cum[-1] = 1.0
        n_max = self.max_particles
        anc = np.minimum(np.searchsorted(cum, rng.random(n_max), side="right"), len(cum) - 1)
        keys = self.bins(particles, state_space)[anc]
        seen: set[tuple[int, int, int]] = set()
        count = 0
        while count < n_max:
            stop = min(count + self.batch, n_max)
            seen.update(map(tuple, keys[count:stop].tolist()))
            count = stop
            if count >= max(self.min_particles, kld_bound(len(seen), self.epsilon, self.delta)):
                break
        return np.asarray(particles[anc[:count]])
