"""State extraction: one estimate from weighted particles.

Recommended import: ``from estimators import extraction``.

An extractor is ``extract(particles (N, d), weights (N,), state_space) -> (d,)``, with normalised
weights; options (like ``radius``) are keyword-only parameters bound with :func:`make`.

* ``max_weight``: the report's method, the most highly weighted particle;
* ``mean``: the weighted mean with a circular mean for angles;
* ``subtractive``: Chiu's subtractive clustering on the weighted particles over the position.
  The potential of particle ``i`` is ``P_i = sum_j w_j exp(-4 |p_i - p_j|^2 / r_a^2)``
  (squared distances, positions only, ``r_a`` = ``radius``); the estimate is the state of the
  first cluster centre, the particle of highest potential. (Chiu's later centres come from
  potentials reduced around the earlier ones with the squash radius ``r_b = 1.5 r_a``, so
  their potential is lower by construction: the first centre *is* the strongest cluster, and
  only ``r_a`` matters for the estimate.) ``subtractive_exact`` is the O(N^2) reference;
  ``subtractive``, the default, bins the weighted positions on a grid, smooths them with the
  same (separable) Gaussian kernel to rank the particles, and evaluates the exact potential
  of the ``candidates`` best-ranked particles only: O(N * candidates + grid). It returns the
  exact method's particle unless the exact argmax falls outside the candidates; the tests
  bound the difference: the fast pick's exact potential is within 0.1% of the maximum.

:data:`EXTRACTORS` maps config names to extractors; :func:`make` resolves a name and options.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from models.arrays import FloatArray
from models.base import StateSpace
from models.errors import EstimationError

Extractor = Callable[[FloatArray, FloatArray, StateSpace], FloatArray]


def max_weight(particles: FloatArray, weights: FloatArray, state_space: StateSpace) -> FloatArray:
    """The state of the most highly weighted particle (first one on ties)."""
    return np.array(particles[int(np.argmax(weights))], dtype=np.float64)


def mean(particles: FloatArray, weights: FloatArray, state_space: StateSpace) -> FloatArray:
    """Weighted mean, circular for the angle dimensions."""
    return state_space.weighted_mean(particles, weights)


#: The lab's cluster radius was 3 lidar sigmas (2.25 cm), far below the spread of a particle
#: cloud; 0.3 m is about the cloud's spread with the seed's models at 1000 particles.
DEFAULT_RADIUS = 0.3
#: Particles whose exact potential the fast method evaluates.
DEFAULT_CANDIDATES = 64
#: Largest grid (cells per axis) of the fast method; wider clouds get coarser cells.
MAX_GRID = 128


def _positions(particles: FloatArray, state_space: StateSpace) -> FloatArray:
    ix, iy, _ = state_space.pose_indices
    return np.ascontiguousarray(np.asarray(particles, dtype=np.float64)[:, [ix, iy]])


def _check_radius(radius: float) -> float:
    try:
        r = float(radius)
    except (TypeError, ValueError):
        r = float("nan")  # not a number: the clear error below
    if isinstance(radius, bool) or not (np.isfinite(r) and r > 0):
        raise EstimationError(f"extractor.radius must be > 0 m, got {radius!r}")
    return r


def subtractive_potentials(
    positions: FloatArray, weights: FloatArray, radius: float, rows: NDArray[np.int64] | None = None
) -> FloatArray:
    """Chiu's weighted potentials ``P_i = sum_j w_j exp(-4 |p_i - p_j|^2 / r_a^2)``.

    For every particle (``rows=None``, O(N^2), in blocks of 512 rows) or only for ``rows``.
    """
    p = np.asarray(positions, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    alpha = 4.0 / float(radius) ** 2
    px, py = p[:, 0], p[:, 1]
    idx = np.arange(p.shape[0]) if rows is None else np.asarray(rows)
    out = np.empty(idx.shape[0])
    for start in range(0, idx.shape[0], 512):
        q = idx[start : start + 512]
        d2 = (px[q, None] - px[None, :]) ** 2 + (py[q, None] - py[None, :]) ** 2
        # Clipped at exp(-700) ~ 1e-304: far-away pairs would otherwise underflow, and
        # underflowing exp() is an order of magnitude slower than the kernel itself.
        out[start : start + 512] = np.exp(np.maximum(-alpha * d2, -700.0)) @ w
    return out


def subtractive_exact(
    particles: FloatArray,
    weights: FloatArray,
    state_space: StateSpace,
    *,
    radius: float = DEFAULT_RADIUS,
) -> FloatArray:
    """Chiu's first cluster centre by the exact O(N^2) potentials (the test reference)."""
    r = _check_radius(radius)
    pot = subtractive_potentials(_positions(particles, state_space), weights, r)
    return np.array(particles[int(np.argmax(pot))], dtype=np.float64)


def _grid_ranking(positions: FloatArray, weights: FloatArray, radius: float) -> FloatArray:
    """Approximate potentials (a binned kernel estimate, accurate to O(cell^2)).

    The weights are spread on the grid nodes by linear (cloud-in-cell) binning, smoothed by the
    kernel (a separable Gaussian of sigma = r_a / sqrt(8)) and read back at each particle by
    bilinear interpolation from the same four nodes; cells are sigma / 4 (coarser for clouds
    wider than ``MAX_GRID`` cells).
    """
    sigma = radius / np.sqrt(8.0)  # exp(-4 d^2 / r^2) = exp(-d^2 / (2 sigma^2))
    lo = positions.min(axis=0)
    span = positions.max(axis=0) - lo
    cell = max(sigma / 4.0, float(span.max()) / (MAX_GRID - 2), 1e-12)
    g = (positions - lo) / cell
    base = np.floor(g).astype(np.int64)
    frac = g - base
    shape = (int(base[:, 0].max()) + 2, int(base[:, 1].max()) + 2)
    corners = []
    for di, dj in ((0, 0), (1, 0), (0, 1), (1, 1)):
        share = (frac[:, 0] if di else 1.0 - frac[:, 0]) * (frac[:, 1] if dj else 1.0 - frac[:, 1])
        corners.append(((base[:, 0] + di) * shape[1] + base[:, 1] + dj, share))
    grid = np.zeros(shape[0] * shape[1])
    for flat, share in corners:
        grid += np.bincount(flat, weights=weights * share, minlength=grid.size)
    # Linear binning and bilinear read-back each add a variance of cell^2 / 6 per axis.
    sigma_cells = np.sqrt(max((sigma / cell) ** 2 - 1.0 / 3.0, 0.25))
    from scipy import ndimage  # imported here: ~0.5 s at start-up for runs that never cluster

    smooth = ndimage.gaussian_filter(
        grid.reshape(shape), sigma_cells, mode="constant", truncate=3.5
    ).reshape(-1)
    return np.asarray(sum(smooth[flat] * share for flat, share in corners))


def subtractive(
    particles: FloatArray,
    weights: FloatArray,
    state_space: StateSpace,
    *,
    radius: float = DEFAULT_RADIUS,
    candidates: int = DEFAULT_CANDIDATES,
) -> FloatArray:
    """Chiu's first cluster centre, fast: grid-ranked candidates, exact potentials for those.

    ``radius`` is Chiu's ``r_a`` (m); ``candidates`` the number of best-ranked particles whose
    exact potential is computed (the whole cloud when N is not larger).
    """
    r = _check_radius(radius)
    w = np.asarray(weights, dtype=np.float64)
    pos = _positions(particles, state_space)
    n = pos.shape[0]
    m = int(candidates)
    if m < 1:
        raise EstimationError(f"extractor.candidates must be >= 1, got {candidates!r}")
    if n <= m:
        rows = np.arange(n)
    else:
        rank = _grid_ranking(pos, w, r)
        rows = np.argpartition(-rank, m - 1)[:m]
    pot = subtractive_potentials(pos, w, r, rows)
    return np.array(particles[int(rows[int(np.argmax(pot))])], dtype=np.float64)


EXTRACTORS: dict[str, Extractor] = {
    "max_weight": max_weight,
    "mean": mean,
    "subtractive": subtractive,
    "subtractive_exact": subtractive_exact,
}


def get(name: str) -> Extractor:
    """The extractor registered under ``name``; a clear error listing the valid names otherwise."""
    try:
        return EXTRACTORS[name]
    except KeyError:
        raise EstimationError(
            f"unknown extractor {name!r}; valid: {', '.join(sorted(EXTRACTORS))}"
        ) from None


def options(name: str) -> tuple[str, ...]:
    """The keyword-only options of the extractor ``name`` (e.g. ``("radius", "candidates")``)."""
    return _keyword_only(get(name))


@functools.cache
def _keyword_only(fn: Extractor) -> tuple[str, ...]:
    sig = inspect.signature(fn)
    return tuple(p.name for p in sig.parameters.values() if p.kind is p.KEYWORD_ONLY)


def make(name: str, **opts: Any) -> Extractor:
    """The extractor ``name`` with its options bound (``functools.partial``), validated."""
    fn = get(name)
    valid = options(name)
    unknown = sorted(set(opts) - set(valid))
    if unknown:
        raise EstimationError(
            f"extractor ({name}): unknown option(s) {unknown}; valid: {sorted(valid)}"
        )
    if "radius" in opts:
        _check_radius(opts["radius"])
    if "candidates" in opts and not (
        isinstance(opts["candidates"], int)
        and not isinstance(opts["candidates"], bool)
        and opts["candidates"] >= 1
    ):
        raise EstimationError(
            f"extractor.candidates must be an integer >= 1, got {opts['candidates']!r}"
        )
    return functools.partial(fn, **opts) if opts else fn
