"""Resampling schemes: ``scheme(rng, weights, num_samples) -> ancestors (M,) int64``.

Recommended import: ``from estimators import resampling``.

All four are O(N) (one sorted uniform stream and a merge against the cumulative weights, or a
binary search for the i.i.d. multinomial draws), draw only from the explicit
``numpy.random.Generator`` and never select a zero-weight particle (the last cumulative value is
pinned to 1 and queries use ``side="right"``).

* ``multinomial``: i.i.d. draws from the weights (the report's Algorithm 2: a uniform draw and
  a search of the cumulative sum, here a binary search instead of the linear scan);
* ``stratified``: one uniform in each of the M strata ``[(i + U_i)/M]``;
* ``systematic``: one uniform shared by all strata ``[(i + U)/M]``;
* ``residual``: ``floor(M w_i)`` copies deterministically, the rest multinomially.

:data:`RESAMPLERS` maps config names to schemes; :func:`get` resolves a name with a clear error.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from models.arrays import FloatArray
from models.errors import EstimationError

IntArray = NDArray[np.int64]
Resampler = Callable[[np.random.Generator, FloatArray, int], IntArray]


def _cumulative(weights: FloatArray) -> FloatArray:
    c = np.cumsum(np.asarray(weights, dtype=np.float64))
    c /= c[-1]
    c[-1] = 1.0
    return c


def _inverse_cdf(sorted_uniforms: FloatArray, weights: FloatArray) -> IntArray:
    idx = np.searchsorted(_cumulative(weights), sorted_uniforms, side="right")
    return np.minimum(idx, len(weights) - 1).astype(np.int64)


def multinomial(rng: np.random.Generator, weights: FloatArray, num_samples: int) -> IntArray:
    """I.i.d. ancestors with ``P(a = i) = w_i`` (Algorithm 2 with a binary search)."""
    return _inverse_cdf(rng.random(num_samples), weights)


def stratified(rng: np.random.Generator, weights: FloatArray, num_samples: int) -> IntArray:
    """One uniform per stratum ``[i/M, (i+1)/M)``."""
    u = (np.arange(num_samples) + rng.random(num_samples)) / num_samples
    return _inverse_cdf(u, weights)


def systematic(rng: np.random.Generator, weights: FloatArray, num_samples: int) -> IntArray:
    """One shared uniform offset for all strata (lowest variance of the four in practice)."""
    u = (np.arange(num_samples) + rng.random()) / num_samples
    return _inverse_cdf(u, weights)


def residual(rng: np.random.Generator, weights: FloatArray, num_samples: int) -> IntArray:
    """``floor(M w_i)`` deterministic copies, then multinomial on the residual weights."""
    w = np.asarray(weights, dtype=np.float64)
    copies = np.floor(num_samples * w).astype(np.int64)
    det = np.repeat(np.arange(len(w), dtype=np.int64), copies)
    rest = num_samples - det.size
    if rest == 0:
        return det
    res = num_samples * w - copies
    res = np.clip(res, 0.0, None)
    if res.sum() <= 0:
        res = w
    extra = multinomial(rng, res / res.sum(), rest)
    return np.concatenate([det, extra])


RESAMPLERS: dict[str, Resampler] = {
    "multinomial": multinomial,
    "stratified": stratified,
    "systematic": systematic,
    "residual": residual,
}


def get(name: str) -> Resampler:
    """The scheme registered under ``name``; a clear error listing the valid names otherwise."""
    try:
        return RESAMPLERS[name]
    except KeyError:
        raise EstimationError(
            f"unknown resampler {name!r}; valid: {', '.join(sorted(RESAMPLERS))}"
        ) from None
