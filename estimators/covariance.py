"""Covariance health for the Gaussian filters: detect and repair, or report, never propagate NaN.

Recommended import: ``from estimators.covariance import repair_covariance``.

Round-off, a singular process noise (``motion.sigma_yaw=0``: the seed's yaw row of ``F`` is zero,
so the yaw variance becomes exactly 0) or an ill-conditioned update can leave a covariance
asymmetric, singular or with a slightly negative eigenvalue. The UKF's sigma points then need a
Cholesky factor that does not exist, and the EKF's next gain can blow up. :func:`repair_covariance`

1. rejects a covariance with a NaN or infinite entry: that is a diverged filter, nothing to
   repair; it raises :class:`~estimators.gaussian.FilterDivergence` (one line, exit code 2);
2. symmetrises, ``(P + P^T) / 2`` (not counted as a repair: round-off);
3. if it has no Cholesky factor (not positive definite), floors the eigenvalues at
   ``max(abs_floor, rel_floor * largest |eigenvalue|)``: ``P = V diag(max(w, floor)) V^T``.
   Clipping the eigenvalues of the symmetric part gives the nearest positive semi-definite
   matrix in the Frobenius norm (Higham 1988); the floor keeps it positive definite. This is
   counted as a repair (the step's ``recovered`` flag).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.base import FloatArray
from estimators.gaussian import FilterDivergence

#: Default eigenvalue floor relative to the largest eigenvalue (well above float64 round-off
#: of ~1e-16, well below any variance a filter means).
REL_FLOOR = 1e-12
#: Absolute floor (variance units), for an all-zero covariance.
ABS_FLOOR = 1e-18


@dataclass(frozen=True)
class Repair:
    """A checked covariance: the (possibly repaired) matrix, whether it was repaired, and the
    smallest eigenvalue of the symmetrised input (NaN when its Cholesky factor existed and the
    eigenvalues were not needed)."""

    cov: FloatArray
    repaired: bool
    min_eigenvalue: float


def repair_covariance(
    p: FloatArray,
    *,
    what: str = "covariance",
    rel_floor: float = REL_FLOOR,
    abs_floor: float = ABS_FLOOR,
) -> Repair:
    """Symmetrise ``p`` and floor its eigenvalues; raise on a non-finite entry (see module)."""
    a = np.asarray(p, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"{what}: a covariance must be square, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise FilterDivergence(f"{what}: the covariance is no longer finite (the filter diverged)")
    sym = 0.5 * (a + a.T)
    try:  # the fast path: a Cholesky factor exists, so it is positive definite ...
        chol = np.linalg.cholesky(sym)
        # ... and not numerically singular (L_ii^2 >= the smallest eigenvalue, so a tiny pivot
        # means a tiny eigenvalue; the trace bounds the largest one).
        if float(np.min(chol.diagonal())) ** 2 >= max(abs_floor, rel_floor * np.trace(sym)):
            return Repair(cov=sym, repaired=False, min_eigenvalue=float("nan"))
    except np.linalg.LinAlgError:
        pass
    w, v = np.linalg.eigh(sym)
    floor = max(abs_floor, rel_floor * float(np.max(np.abs(w))))
    lowest = float(w[0])
    if lowest >= floor:
        return Repair(cov=sym, repaired=False, min_eigenvalue=lowest)
    fixed = (v * np.maximum(w, floor)) @ v.T
    return Repair(cov=0.5 * (fixed + fixed.T), repaired=True, min_eigenvalue=lowest)


def is_positive_definite(p: FloatArray) -> bool:
    """Whether ``p`` is finite, symmetric (to 1e-12 relative) and has a Cholesky factor."""
    a = np.asarray(p, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or not np.all(np.isfinite(a)):
        return False
    scale = max(float(np.max(np.abs(a))), 1e-300)
    if np.max(np.abs(a - a.T)) > 1e-12 * scale:
        return False
    try:
        np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        return False
    return True
