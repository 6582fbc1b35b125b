"""State extraction: one estimate from weighted particles.

Recommended import: ``from estimators import extraction``.

An extractor is ``extract(particles (N, d), weights (N,), state_space) -> (d,)``, with normalised
weights. ``max_weight`` is the report's method; ``mean`` is the weighted mean with a circular mean
for angles. :data:`EXTRACTORS` maps config names to extractors.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from models.base import StateSpace
from models.errors import EstimationError

FloatArray = NDArray[np.float64]
Extractor = Callable[[FloatArray, FloatArray, StateSpace], FloatArray]


def max_weight(particles: FloatArray, weights: FloatArray, state_space: StateSpace) -> FloatArray:
    """The state of the most highly weighted particle (first one on ties)."""
    return np.array(particles[int(np.argmax(weights))], dtype=np.float64)


def mean(particles: FloatArray, weights: FloatArray, state_space: StateSpace) -> FloatArray:
    """Weighted mean, circular for the angle dimensions."""
    return state_space.weighted_mean(particles, weights)


EXTRACTORS: dict[str, Extractor] = {"max_weight": max_weight, "mean": mean}


def get(name: str) -> Extractor:
    """The extractor registered under ``name``; a clear error listing the valid names otherwise."""
    try:
        return EXTRACTORS[name]
    except KeyError:
        raise EstimationError(
            f"unknown extractor {name!r}; valid: {', '.join(sorted(EXTRACTORS))}"
        ) from None
