"""Compiled (numba) fast subtractive clustering: the kernel of :func:`extraction.subtractive`.

Recommended import: ``from estimators import _subtractive`` (private: the public entry points
are :func:`estimators.extraction.subtractive` on the numpy path and the PF's compiled path,
which calls :func:`pick` from :func:`estimators._kernels.episode`).

:func:`pick` returns the particle that :func:`estimators.extraction.subtractive` returns for the
same positions, weights, ``radius`` and ``candidates``, by the same steps:

1. **grid ranking** (when ``N > candidates``): cells ``max(sigma / 4, span / (MAX_GRID - 2),
   1e-12)`` with ``sigma = r_a / sqrt(8)``; the weights spread on the grid nodes by
   cloud-in-cell (linear) binning; smoothed by ``scipy.ndimage.gaussian_filter``'s kernel
   (``sigma_cells = sqrt(max((sigma / cell)^2 - 1/3, 0.25))``, ``truncate = 3.5``: radius
   ``int(3.5 sigma_cells + 0.5)`` cells, taps ``exp(-x^2 / (2 sigma_cells^2))`` normalised,
   zero padding (``mode="constant"``), along axis 0 and then axis 1); each particle's rank read
   back bilinearly from its four nodes;
2. **candidates**: the ``candidates`` best-ranked particles (all of them when ``N`` is not
   larger). Ties at the cut are broken by the lower particle index (numpy's ``argpartition``
   breaks them arbitrarily; ranks are sums of real-valued shares, so exact ties need exactly
   coincident particles);
3. **exact potentials** of the candidates, ``P_i = sum_j w_j exp(max(-4 |p_i - p_j|^2 / r_a^2,
   -700))`` (the same -700 clip), and the candidate of highest potential (the lowest index on
   exact ties; numpy's order of candidates is ``argpartition``'s, so on exact potential ties
   the two may pick different, equally good particles: the same position).

Arithmetic differs from numpy's only in rounding (summation order, fused multiply-adds): the
ranks and potentials agree to ~1e-15 relative, so the pick is the same except when two
candidates' potentials, or the ranks at the cut, are equal to that level (the tests check both
cases). The pair loop of step 3 (``candidates x N`` kernel evaluations, the dominant cost) has
no calls in its innermost loop but the inlined exponential.

Weights must be finite and ``>= 0`` (normalised or not: the pick does not depend on their
scale). ``subtractive_exact`` has no kernel (its O(N^2) cost is the point of the fast method).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from estimators._vmath import vexp

#: As in :mod:`estimators._kernels` (no nnan/ninf).
_FM = {"nsz", "arcp", "contract", "afn", "reassoc"}

#: As :data:`estimators.extraction.MAX_GRID` (the tests check they agree).
MAX_GRID = 128
TRUNCATE = 3.5
CLIP = -700.0


def _jit(fn):
    return nb.njit(cache=True, fastmath=_FM, error_model="numpy")(fn)


@_jit
def gaussian_taps(sigma_cells):
    """``scipy.ndimage``'s 1-D Gaussian kernel for ``sigma_cells`` and ``truncate = 3.5``."""
    r = int(TRUNCATE * sigma_cells + 0.5)
    c = -0.5 / (sigma_cells * sigma_cells)
    k = np.empty(2 * r + 1)
    s = 0.0
    for t in range(2 * r + 1):
        x = t - r
        k[t] = math.exp(c * (x * x))
        s += k[t]
    for t in range(2 * r + 1):
        k[t] /= s
    return k


@_jit
def grid_ranking(x, y, w, radius):
    """The grid ranks of :func:`estimators.extraction._grid_ranking` (``(N,)``)."""
    n = x.shape[0]
    sigma = radius / math.sqrt(8.0)
    lox = hix = x[0]
    loy = hiy = y[0]
    for i in range(1, n):
        lox = min(lox, x[i])
        hix = max(hix, x[i])
        loy = min(loy, y[i])
        hiy = max(hiy, y[i])
    span = max(hix - lox, hiy - loy)
    cell = max(sigma / 4.0, span / (MAX_GRID - 2), 1e-12)
    bx = np.empty(n, dtype=np.int64)
    by = np.empty(n, dtype=np.int64)
    fx = np.empty(n)
    fy = np.empty(n)
    mx = 0
    my = 0
    for i in range(n):
        gx = (x[i] - lox) / cell
        gy = (y[i] - loy) / cell
        ix = math.floor(gx)
        iy = math.floor(gy)
        bx[i] = np.int64(ix)
        by[i] = np.int64(iy)
        fx[i] = gx - ix
        fy[i] = gy - iy
        mx = max(mx, bx[i])
        my = max(my, by[i])
    sx = mx + 2
    sy = my + 2
    sc = math.sqrt(max((sigma / cell) ** 2 - 1.0 / 3.0, 0.25))
    k = gaussian_taps(sc)
    r = (k.shape[0] - 1) // 2
    taps = 2 * r + 1
    # The binned weights, with r zero rows above and below (mode="constant" along axis 0).
    g = np.zeros((sx + 2 * r, sy))
    for i in range(n):
        a = bx[i] + r
        b = by[i]
        ux = fx[i]
        uy = fy[i]
        wi = w[i]
        g[a, b] += wi * ((1.0 - ux) * (1.0 - uy))
        g[a + 1, b] += wi * (ux * (1.0 - uy))
        g[a, b + 1] += wi * ((1.0 - ux) * uy)
        g[a + 1, b + 1] += wi * (ux * uy)
    # Axis 0, into h with r zero columns either side (mode="constant" along axis 1).
    h = np.zeros((sx, sy + 2 * r))
    for a in range(sx):
        for t in range(taps):
            kt = k[t]
            for b in range(sy):
                h[a, r + b] += kt * g[a + t, b]
    # Axis 1.
    s = np.zeros((sx, sy))
    for a in range(sx):
        for t in range(taps):
            kt = k[t]
            for b in range(sy):
                s[a, b] += kt * h[a, b + t]
    rank = np.empty(n)
    for i in range(n):
        a = bx[i]
        b = by[i]
        ux = fx[i]
        uy = fy[i]
        rank[i] = (
            s[a, b] * ((1.0 - ux) * (1.0 - uy))
            + s[a + 1, b] * (ux * (1.0 - uy))
            + s[a, b + 1] * ((1.0 - ux) * uy)
            + s[a + 1, b + 1] * (ux * uy)
        )
    return rank


@_jit
def top_rows(rank, m):
    """Indices of the ``m`` largest ``rank`` values, ascending (ties at the cut: the lower
    indices). ``m <= N``."""
    n = rank.shape[0]
    cut = np.partition(rank, n - m)[n - m]  # the m-th largest
    ties = m
    for i in range(n):
        if rank[i] > cut:
            ties -= 1
    rows = np.empty(m, dtype=np.int64)
    j = 0
    for i in range(n):
        v = rank[i]
        if v > cut or (v == cut and ties > 0):
            if v == cut:
                ties -= 1
            rows[j] = i
            j += 1
    return rows


@_jit
def candidate_rows(x, y, w, radius, candidates):
    """The particles whose exact potential is computed, in ascending index order."""
    n = x.shape[0]
    if n <= candidates:
        return np.arange(n)
    return top_rows(grid_ranking(x, y, w, radius), candidates)


@_jit
def potentials(x, y, w, radius, rows):
    """Exact potentials of the particles ``rows`` (the -700 clip of the numpy path)."""
    n = x.shape[0]
    alpha = 4.0 / (radius * radius)
    out = np.empty(rows.shape[0])
    for c in range(rows.shape[0]):
        xi = x[rows[c]]
        yi = y[rows[c]]
        acc = 0.0
        for j in range(n):
            dx = xi - x[j]
            dy = yi - y[j]
            e = -alpha * (dx * dx + dy * dy)
            e = e if e > CLIP else CLIP
            acc += w[j] * vexp(e)
        out[c] = acc
    return out


@_jit
def pick(x, y, w, radius, candidates):
    """Index of Chiu's first cluster centre by the fast method (see the module docstring)."""
    rows = candidate_rows(x, y, w, radius, candidates)
    pot = potentials(x, y, w, radius, rows)
    best = 0
    for c in range(1, rows.shape[0]):
        if pot[c] > pot[best]:
            best = c
    return rows[best]


def subtractive_pick(
    x: np.ndarray, y: np.ndarray, w: np.ndarray, radius: float, candidates: int
) -> int:
    """:func:`pick` on any array-likes: the index of the particle
    :func:`estimators.extraction.subtractive` returns (``x``, ``y``, ``w`` of shape ``(N,)``)."""
    xs = np.ascontiguousarray(x, dtype=np.float64)
    ys = np.ascontiguousarray(y, dtype=np.float64)
    ws = np.ascontiguousarray(w, dtype=np.float64)
    if not (xs.ndim == ys.ndim == ws.ndim == 1 and xs.shape == ys.shape == ws.shape):
        raise ValueError("subtractive_pick: x, y and w must be 1-D of one length")
    if xs.shape[0] == 0:
        raise ValueError("subtractive_pick: no particles")
    return int(pick(xs, ys, ws, float(radius), int(candidates)))
