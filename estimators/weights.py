"""Log-weights: normalisation with log-sum-exp and the effective sample size.

Recommended import: ``from estimators import weights``.

Log-weights are the source of truth; normalised weights are ``exp(lw - logsumexp(lw))``, never
a division of raw products (which underflows for 1000 particles and a 7.5 mm lidar).
"""

from __future__ import annotations

import numpy as np

from models.arrays import FloatArray


def log_sum_exp(log_weights: FloatArray) -> float:
    """``log(sum(exp(lw)))``, stable; ``-inf`` when every entry is ``-inf`` (or NaN)."""
    lw = np.asarray(log_weights, dtype=np.float64)
    finite = lw[np.isfinite(lw)]
    if finite.size == 0:
        return -np.inf
    m = float(np.max(finite))
    return m + float(np.log(np.sum(np.exp(finite - m))))


def normalize(log_weights: FloatArray) -> tuple[FloatArray, float]:
    """Normalised weights ``(N,)`` and the log-normaliser (log mean weight + log N).

    NaN entries count as ``-inf``. If no entry is finite, the weights are *not* defined: the
    returned weights are uniform and the log-normaliser is ``-inf`` so the caller can detect
    the degeneracy (see the PF's recovery).
    """
    lw = np.where(np.isnan(log_weights), -np.inf, np.asarray(log_weights, dtype=np.float64))
    lse = log_sum_exp(lw)
    n = lw.shape[0]
    if not np.isfinite(lse):
        return np.full(n, 1.0 / n), -np.inf
    w = np.exp(lw - lse)
    w /= w.sum()
    return w, lse


def ess(weights: FloatArray) -> float:
    """Effective sample size ``1 / sum(w^2)`` of normalised weights, in ``[1, N]``."""
    w = np.asarray(weights, dtype=np.float64)
    return float(1.0 / np.sum(w * w))
