"""Compiled (numba) fast subtractive clustering: the kernel of :func:`extraction.subtractive`.

Recommended import: ``from estimators.compiled import subtractive`` (the public entry points
are :func:`estimators.extraction.subtractive` on the numpy path and the PF's compiled path,
which calls :func:`pick` from :func:`estimators.compiled.step.episode`).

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

Step 3 runs in two stages with the same answer as evaluating every candidate exactly
(:func:`best_row`): every candidate's potential with a cheaper exponential (a degree-7
polynomial, relative error below :data:`SCREEN_REL` = 1e-8: :func:`screened_potentials`), then
the exact potential (:func:`models.kernels.vmath.vexp`, 2 ulp) only for the candidates within that
error of the best, which include every maximiser (on the seed PF's clouds: one candidate).
The pair loops (``candidates x N`` kernel evaluations, the dominant cost) have no calls in
their innermost loop but the inlined exponential, so LLVM vectorises them.

Arithmetic differs from numpy's only in rounding (summation order, fused multiply-adds, the
exponential's 2 ulp): the ranks and potentials agree to ~1e-15 relative, so the pick is the same
except when two candidates' potentials, or the ranks at the cut, are equal to that level (the
tests check both cases).

Weights must be finite and ``>= 0`` (normalised or not: the pick does not depend on their
scale). Positions that are not all finite (where the numpy method raises) never index outside
the grid: the ranks are then the weights. ``subtractive_exact`` has no kernel (its O(N^2) cost
is the point of the fast method).

numba's on-disk cache of :func:`estimators.compiled.step.episode`, which inlines :func:`pick`, does
not notice edits to this file: after changing it, run ``python -m estimators.compiled.cache
--clear``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from models.kernels.vmath import (
    _LN2_HI,
    _LN2_LO,
    _LOG2E,
    KERNEL_FASTMATH,
    _f64_as_i64,
    _i64_as_f64,
    vexp,
)

_FM = KERNEL_FASTMATH

#: As :data:`estimators.extraction.MAX_GRID` (the tests check they agree).
MAX_GRID = 128
TRUNCATE = 3.5
CLIP = -700.0
#: Bound on the relative error of :func:`_exp_screen` on ``[-700, 0]`` (measured: 7e-9; the
#: Taylor remainder ``(ln2/2)^8 / 8! * e^(ln2/2)`` is 7.5e-9).
SCREEN_REL = 1e-8
#: 1.5 * 2**52 + 1023: ``x + _SHIFT`` rounds ``x`` to an integer ``k`` held, plus the exponent
#: bias, in the low mantissa bits (|k| < 2**51), so ``bits << 52`` is the double ``2**k``.
_SHIFT = 6755399441055744.0 + 1023.0
_I52 = np.int64(52)
_T2 = 1.0 / 2.0
_T3 = 1.0 / 6.0
_T4 = 1.0 / 24.0
_T5 = 1.0 / 120.0
_T6 = 1.0 / 720.0
_T7 = 1.0 / 5040.0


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
    total = 0.0  # NaN or infinite if any position is (or, harmlessly, if the sum overflows)
    for i in range(n):
        total += x[i] + y[i]
        lox = min(lox, x[i])
        hix = max(hix, x[i])
        loy = min(loy, y[i])
        hiy = max(hiy, y[i])
    if not math.isfinite(total):  # no grid: floor(NaN) is no index
        return w.copy()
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
    g = np.zeros((sx, sy))
    for i in range(n):
        a = bx[i]
        b = by[i]
        ux = fx[i]
        uy = fy[i]
        wi = w[i]
        g[a, b] += wi * ((1.0 - ux) * (1.0 - uy))
        g[a + 1, b] += wi * (ux * (1.0 - uy))
        g[a, b + 1] += wi * ((1.0 - ux) * uy)
        g[a + 1, b + 1] += wi * (ux * uy)
    # The separable smoothing, axis 0 then axis 1, over the taps that meet the grid (the
    # zero padding of mode="constant" contributes nothing).
    h = np.zeros((sx, sy))
    for a in range(sx):
        hrow = h[a]
        for i in range(max(0, a - r), min(sx, a + r + 1)):
            kt = k[i - a + r]
            grow = g[i]
            for b in range(sy):
                hrow[b] += kt * grow[b]
    s = np.zeros((sx, sy))
    for a in range(sx):
        srow = s[a]
        hrow = h[a]
        for t in range(max(0, r - sy + 1), min(2 * r + 1, r + sy)):
            kt = k[t]
            d = t - r
            lo = max(0, -d)
            src = hrow[lo + d : min(sy, sy - d) + d]
            dst = srow[lo : min(sy, sy - d)]
            for b in range(dst.shape[0]):
                dst[b] += kt * src[b]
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
def kth_smallest(a, k):
    """The ``k``-th smallest entry (0-based) of ``a``, reordering ``a`` (Hoare's quickselect
    with a median-of-three pivot; ``a`` without NaN)."""
    lo = 0
    hi = a.shape[0] - 1
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] < a[lo]:
            a[mid], a[lo] = a[lo], a[mid]
        if a[hi] < a[lo]:
            a[hi], a[lo] = a[lo], a[hi]
        if a[hi] < a[mid]:
            a[hi], a[mid] = a[mid], a[hi]
        pivot = a[mid]
        i = lo
        j = hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return a[k]
    return a[k]


@_jit
def top_rows(rank, m):
    """Indices of the ``m`` largest ``rank`` values, ascending (ties at the cut: the lower
    indices). ``m <= N``."""
    n = rank.shape[0]
    cut = kth_smallest(rank.copy(), n - m)  # the m-th largest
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


@nb.njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _exp_screen(x):
    """``exp(x)`` for ``x`` in ``[-700, 0]`` within :data:`SCREEN_REL` (degree-7 Taylor
    polynomial after Cody-Waite reduction; no range checks: the caller clips). Compiled with
    ``contract`` only, so ``t - _SHIFT`` is not folded away."""
    t = x * _LOG2E + _SHIFT
    k = t - _SHIFT  # round(x / ln 2)
    r = (x - k * _LN2_HI) - k * _LN2_LO
    p = _T6 + r * _T7
    p = _T5 + r * p
    p = _T4 + r * p
    p = _T3 + r * p
    p = _T2 + r * p
    p = 1.0 + r * p
    p = 1.0 + r * p
    return p * _i64_as_f64(_f64_as_i64(t) << _I52)


@_jit
def _pair_potentials(x, y, w, radius, rows, exact):
    """``sum_j w_j exp(max(-alpha |p_i - p_j|^2, -700))`` for ``i`` in ``rows``, the
    exponential :func:`~models.kernels.vmath.vexp` if ``exact`` else :func:`_exp_screen` (the
    choice is loop-invariant: LLVM hoists it out of the vectorised inner loop)."""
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
            acc += w[j] * (vexp(e) if exact else _exp_screen(e))
        out[c] = acc
    return out


@_jit
def potentials(x, y, w, radius, rows):
    """Exact potentials of the particles ``rows`` (the -700 clip of the numpy path)."""
    return _pair_potentials(x, y, w, radius, rows, True)


@_jit
def screened_potentials(x, y, w, radius, rows):
    """The potentials of ``rows`` with :func:`_exp_screen`: within a relative
    ``SCREEN_REL + 2 N 2^-53`` of :func:`potentials`."""
    return _pair_potentials(x, y, w, radius, rows, False)


@_jit
def best_row(x, y, w, radius, rows):
    """The entry of ``rows`` of highest :func:`potentials` (the first one on ties).

    Two stages, the same answer as ``argmax(potentials(...))``: every candidate's potential
    with the cheaper :func:`_exp_screen` (``Q_c`` within a relative ``rho`` of ``P_c``), then
    ``P_c`` only for the contenders ``Q_c >= Q_max (1 - rho) / (1 + rho)``, which include
    every maximiser of ``P``.
    """
    q = screened_potentials(x, y, w, radius, rows)
    rho = SCREEN_REL + 2.0 * x.shape[0] * 2.0**-53
    qmax = q.max()
    floor = qmax * ((1.0 - rho) / (1.0 + rho))
    m = 0
    for c in range(rows.shape[0]):
        if q[c] >= floor:
            m += 1
    contenders = np.empty(m, dtype=np.int64)
    m = 0
    for c in range(rows.shape[0]):
        if q[c] >= floor:
            contenders[m] = rows[c]
            m += 1
    if m == 1:
        return contenders[0]
    pot = potentials(x, y, w, radius, contenders)
    best = 0
    for c in range(1, m):
        if pot[c] > pot[best]:
            best = c
    return contenders[best]


@_jit
def pick(x, y, w, radius, candidates):
    """Index of Chiu's first cluster centre by the fast method (see the module docstring)."""
    return best_row(x, y, w, radius, candidate_rows(x, y, w, radius, candidates))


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
    if not (np.all(np.isfinite(ws)) and np.all(ws >= 0)):
        raise ValueError("subtractive_pick: weights must be finite and >= 0")
    if not (float(radius) > 0 and np.isfinite(float(radius))) or int(candidates) < 1:
        raise ValueError("subtractive_pick: radius must be > 0 and candidates >= 1")
    return int(pick(xs, ys, ws, float(radius), int(candidates)))
