"""Likelihood tempering (progressive correction) of a particle update.

Recommended import: ``from estimators.tempering import Tempering``.

A likelihood much sharper than the prior cloud puts nearly all the weight on one particle in a
single update. Progressive correction (Oudjane and Musso, "Progressive correction for
regularized particle filters", FUSION 2000) applies it in stages instead:

    p(z | x) = p(z | x)^{a_1} p(z | x)^{a_2} ... ,    a_1 + a_2 + ... = 1

Each exponent is the largest that keeps the effective sample size of the tempered weights
at ``ess_fraction * N`` (found by bisection, the adaptive rule of SMC samplers), and between
stages the cloud is resampled and roughened with the Gaussian kernel of
:mod:`estimators.regularisation`, so the particles move towards the likelihood's mode step by
step before the full likelihood is applied. The stage normalisers multiply to an unbiased
estimate of the measurement's predictive likelihood, so the step's log-likelihood stays
comparable with an untempered update's. The PF only tempers an update whose single-stage
ESS would fall below ``ess_fraction * N``; at most ``max_stages`` stages are used, the last one
applying whatever exponent remains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.base import FloatArray
from estimators.weights import ess, normalize
from models.errors import EstimationError


def tempered_ess(log_weights: FloatArray, log_lik: FloatArray, exponent: float) -> float:
    """ESS of the normalised weights ``lw + exponent * ll`` (``-inf`` entries weigh 0)."""
    w, lse = normalize(np.asarray(log_weights) + exponent * np.asarray(log_lik))
    return ess(w) if np.isfinite(lse) else 0.0


def next_exponent(
    log_weights: FloatArray, log_lik: FloatArray, remaining: float, target: float, tol: float = 1e-4
) -> float:
    """The largest ``a`` in ``(0, remaining]`` with ``ESS(lw + a ll) >= target`` (bisection).

    ``remaining`` itself if the full remaining exponent keeps the ESS above ``target``. The ESS
    decreases with ``a`` for a fixed cloud, so bisection converges; ``tol`` is the tolerance
    on ``a`` relative to ``remaining``. Never returns less than ``tol * remaining`` (progress
    is guaranteed even when one particle dominates at any exponent).
    """
    if tempered_ess(log_weights, log_lik, remaining) >= target:
        return remaining
    lo, hi = 0.0, remaining
    while hi - lo > tol * remaining:
        mid = 0.5 * (lo + hi)
        if tempered_ess(log_weights, log_lik, mid) >= target:
            lo = mid
        else:
            hi = mid
    return max(lo, tol * remaining)


@dataclass(frozen=True, kw_only=True)
class Tempering:
    """Progressive correction settings (see the module docstring).

    Parameters
    ----------
    ess_fraction : float
        Target ESS of each stage, as a fraction of the particle count, in (0, 1); also the
        threshold below which an update is tempered.
    max_stages : int
        Most stages per update (>= 2); the last applies the remaining exponent.
    """

    ess_fraction: float = 0.5
    max_stages: int = 8

    def __post_init__(self) -> None:
        if not 0 < self.ess_fraction < 1:
            raise EstimationError(
                f"tempering.ess_fraction must be in (0, 1), got {self.ess_fraction}"
            )
        if not isinstance(self.max_stages, int) or self.max_stages < 2:
            raise EstimationError(
                f"tempering.max_stages must be an integer >= 2, got {self.max_stages!r}"
            )

    def needed(self, log_weights: FloatArray, log_lik: FloatArray) -> bool:
        """Whether applying the whole likelihood at once drops the ESS below the target."""
        n = len(log_weights)
        return tempered_ess(log_weights, log_lik, 1.0) < self.ess_fraction * n
