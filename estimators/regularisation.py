"""Regularisation (roughening) of a resampled particle cloud with a Gaussian kernel.

Recommended import: ``from estimators.regularisation import Regularisation``.

After resampling, a cloud updated by a likelihood much narrower than its spacing is made of
copies of a few particles; with little process noise in some direction (a converged cloud
across the track) the copies stay together and the filter cannot correct itself. The
*post-regularised* particle filter (Musso, Oudjane and Le Gland, "Improving regularised
particle filters", in *Sequential Monte Carlo Methods in Practice*, 2001, ch. 12) replaces the
resampled empirical distribution by a kernel density estimate: each resampled particle is moved
by

    x_i <- x_i + h D eps_i ,    eps_i ~ N(0, I_d),    D D^T = S

where ``S`` is the weighted covariance of the cloud *before* resampling (the kernel follows the
cloud's own spread, so it shrinks as the filter converges) and ``h`` the bandwidth. For a
Gaussian kernel and a Gaussian density the mean integrated squared error is smallest at

    h_opt = (4 / (N (d + 2))) ** (1 / (d + 4))

(``N`` particles, ``d`` dimensions; Silverman 1986, eq. 4.14); ``scale`` multiplies it
(``scale < 1`` is the usual choice for multimodal beliefs). The regularised density has
covariance ``(1 + h^2) S``: that is the covariance the filter reports
(:meth:`Regularisation.inflate`), so its uncertainty is that of the cloud it carries forward.

``D`` is a symmetric square root of ``S`` (eigen-decomposition, negative eigenvalues clipped
to 0), so a singular ``S`` (all particles at one known start, or a state dimension the motion
model resets every step) works: nothing is jittered along a direction without spread.
Angle dimensions are wrapped after the move. ``dims`` restricts the kernel to some state
dimensions (the others are copied unchanged); ``None`` means all.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from estimators.base import FloatArray
from models.base import StateSpace
from models.errors import EstimationError
from models.frames import wrap_angle


def optimal_bandwidth(n: int, d: int) -> float:
    """The MISE-optimal Gaussian-kernel bandwidth ``(4 / (n (d + 2)))^(1 / (d + 4))``."""
    if n < 1 or d < 1:
        raise EstimationError(f"bandwidth needs n >= 1 and d >= 1, got n={n}, d={d}")
    return float((4.0 / (n * (d + 2.0))) ** (1.0 / (d + 4.0)))


def sqrt_psd(cov: FloatArray) -> FloatArray:
    """A symmetric square root ``D`` of a symmetric positive semi-definite matrix (``D D = S``);
    negative eigenvalues (round-off) count as 0."""
    s = 0.5 * (np.asarray(cov, dtype=np.float64) + np.asarray(cov, dtype=np.float64).T)
    vals, vecs = np.linalg.eigh(s)
    return np.asarray((vecs * np.sqrt(np.clip(vals, 0.0, None))) @ vecs.T)


@dataclass(frozen=True, kw_only=True)
class Regularisation:
    """Gaussian-kernel roughening after resampling (see the module docstring).

    Parameters
    ----------
    scale : float
        Multiplier of the optimal bandwidth ``h_opt`` (> 0).
    dims : sequence of int or None
        State dimensions the kernel acts on (``None``: all).
    shrink : bool
        Kernel shrinkage (Liu and West 2001): move each particle towards the cloud's mean by
        ``a = sqrt(1 - h^2)`` before the jitter, so the cloud keeps its covariance ``S``
        instead of growing to ``(1 + h^2) S`` (needs ``h < 1``).
    """

    scale: float = 1.0
    dims: Sequence[int] | None = None
    shrink: bool = False

    def __post_init__(self) -> None:
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise EstimationError(f"regularisation.scale must be > 0, got {self.scale}")
        if self.dims is not None:
            dims = tuple(int(i) for i in self.dims)
            if not dims or len(set(dims)) != len(dims) or min(dims) < 0:
                raise EstimationError(
                    f"regularisation.dims must be distinct indices >= 0 or null, got {self.dims}"
                )
            object.__setattr__(self, "dims", dims)

    def bandwidth(self, n: int, d: int) -> float:
        """``scale * h_opt(n, d)`` for ``d`` jittered dimensions."""
        return self.scale * optimal_bandwidth(n, d)

    def _dims(self, state_space: StateSpace) -> list[int]:
        if self.dims is None:
            return list(range(state_space.dim))
        if max(self.dims) >= state_space.dim:
            raise EstimationError(
                f"regularisation.dims {list(self.dims)} outside the state's {state_space.dim} "
                "dimensions"
            )
        return list(self.dims)

    def inflate(self, cov: FloatArray, n: int, state_space: StateSpace) -> FloatArray:
        """The covariance of the regularised density: ``S + h^2 S`` on the jittered block
        (``S`` itself with ``shrink``)."""
        idx = self._dims(state_space)
        h = self.bandwidth(n, len(idx))
        out = np.array(cov, dtype=np.float64)
        if not self.shrink:
            out[np.ix_(idx, idx)] *= 1.0 + h * h
        return out

    def jitter(
        self,
        particles: FloatArray,
        cov: FloatArray,
        state_space: StateSpace,
        rng: np.random.Generator,
    ) -> FloatArray:
        """Move the ``(N, d)`` resampled particles by ``h D eps`` with ``D D^T = cov`` (the
        cloud's weighted covariance before resampling, ``(d, d)``)."""
        p = np.array(particles, dtype=np.float64)
        n = p.shape[0]
        idx = self._dims(state_space)
        c = np.asarray(cov, dtype=np.float64)[np.ix_(idx, idx)]
        if not np.all(np.isfinite(c)):
            return p
        h = self.bandwidth(n, len(idx))
        d = sqrt_psd(c)
        if self.shrink:
            h = min(h, 0.99)
            centre = state_space.weighted_mean(p, np.full(n, 1.0 / n))
            offset = state_space.residual(p, centre)[:, idx]
            p[:, idx] = centre[idx] + np.sqrt(1.0 - h * h) * offset
        p[:, idx] += h * (rng.standard_normal((n, len(idx))) @ d)
        for i in state_space.angle_indices:
            p[:, i] = wrap_angle(p[:, i])
        return p
