"""Compiled (numba) kernels of the particle filter's hot path for the built-in models.

Recommended import: ``from estimators import _kernels`` (private: the public entry point is
:class:`estimators.particle_filter.ParticleFilter` with ``compiled=...``).

Layout and randomness
---------------------
Particles are kept as a structure of arrays ``P`` of shape ``(5, N)``: rows ``x, y, yaw`` and
the ``cos, sin`` of the yaw (computed once per particle-step in the measurement update and
reused by the next motion step, so a particle-step costs one sine/cosine pair of the state).

Particles are cut into fixed chunks of :data:`CHUNK` particles. Chunk ``c`` owns a
xoshiro256+ generator state ``streams[c]`` (four uint64 words drawn once from the run's numpy
``Generator`` at reset) and draws every random number its particles need from it, in a fixed
order (:func:`draw_chunk`). The chunk layout does not depend on the number of threads, so the
same seed gives the same numbers with 1, 2 or 64 threads, serial or parallel. Resampling draws
from its own state ``streams[n_chunks]``.

Vectorisation: the per-particle loops run over chunk-local views indexed from 0 (so LLVM sees
non-negative indices) and call only :func:`estimators._vmath.vexp` and
:func:`~estimators._vmath.vsincos`, branch-free arithmetic versions of ``exp`` and ``sincos``
(numba's ``math.exp``/``math.sin`` are libm calls, one element at a time: PyPI's llvmlite has
no SVML). LLVM then runs the motion, likelihood and weight loops 4 doubles per instruction;
what stays scalar is the random-number generation, the chunk maximum, the running sum of the
weights and the resampling walk.

Each kernel is compiled twice from the same Python source: a serial version (small ``N``,
where thread start-up costs more than it saves) and a ``parallel=True`` version; both give
bit-identical results because reductions are done per chunk, then over chunks in order.

Semantics mirror the numpy path: :meth:`models.motion.SeedMotion.sample`,
:meth:`models.measurement.SeedPylonMeasurement.log_likelihood`,
:func:`estimators.weights.normalize`, :func:`estimators.weights.ess`, the four schemes of
:mod:`estimators.resampling` (``side="right"`` inverse CDF, last cumulative value pinned to 1),
:func:`estimators.extraction.max_weight` (first index on ties), ``mean`` (circular yaw) and
``subtractive`` (:mod:`estimators._subtractive`, the fast method), and
:meth:`models.base.StateSpace.weighted_cov` (yaw residual wrapped about the circular mean).
"""

from __future__ import annotations

import math
import os
import types

# GNU OpenMP threads spin at barriers for 300,000 iterations by default; on a machine whose
# cores are shared with other work (the norm: laptops, CI runners) a spinning thread that is
# descheduled stalls every step, and the parallel kernels ran 3x *slower* than the serial ones
# in our measurements. Fully passive waiting (OMP_WAIT_POLICY=PASSIVE) fixes that but pays a
# futex wake-up at every one of the two parallel regions of a step (whole runs at N = 1e5 on
# an idle machine: 49.9 M particle-steps/s). A short spin (10,000 iterations, some
# microseconds) bridges the serial gap between the regions and then sleeps: 66.5 M/s. Set
# OMP_WAIT_POLICY or GOMP_SPINCOUNT yourself to choose otherwise. (Read when numba starts its
# OpenMP pool, at the first parallel call, so setting it here is in time.)
if "OMP_WAIT_POLICY" not in os.environ:
    os.environ.setdefault("GOMP_SPINCOUNT", "10000")

import numba as nb
import numpy as np
from numba import prange

from estimators import _subtractive
from estimators._vmath import KERNEL_FASTMATH, vexp, vsincos

#: Particles per chunk (one random stream each). Fixed: results never depend on threads.
CHUNK = 2048
#: ``N`` from which the parallel kernels are used (below it, the serial ones).
PARALLEL_MIN = 16_384

LOG_TINY = float(np.log(np.finfo(float).tiny))
TWO_PI = 2.0 * math.pi
INV_TWO_PI = 1.0 / TWO_PI
PI = math.pi
TWO_M53 = 2.0**-53

# Resampler codes (estimators.resampling names).
MULTINOMIAL, STRATIFIED, SYSTEMATIC, RESIDUAL = 0, 1, 2, 3
RESAMPLER_CODES = {
    "multinomial": MULTINOMIAL,
    "stratified": STRATIFIED,
    "systematic": SYSTEMATIC,
    "residual": RESIDUAL,
}
# Extractor codes (SUBTRACTIVE: estimators._subtractive.pick, the fast method).
MAX_WEIGHT, MEAN, SUBTRACTIVE = 0, 1, 2
EXTRACTOR_CODES = {"max_weight": MAX_WEIGHT, "mean": MEAN, "subtractive": SUBTRACTIVE}

_FM = KERNEL_FASTMATH
_U17 = np.uint64(17)
_U45 = np.uint64(45)
_U19 = np.uint64(19)
_U11 = np.uint64(11)


def _jit(fn):
    return nb.njit(cache=True, fastmath=_FM, error_model="numpy")(fn)


def _jit_pair(fn):
    """(serial, parallel) compiled versions of the same source.

    The parallel one is compiled from a copy of the function under another ``__qualname__``:
    numba's on-disk cache is keyed by qualified name and line, and would otherwise hand the
    serial dispatcher the parallel machine code (or the other way round).
    """
    par = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_parallel")
    par.__qualname__ = fn.__qualname__ + "_parallel"
    par.__doc__ = fn.__doc__
    return (
        nb.njit(cache=True, fastmath=_FM, error_model="numpy")(fn),
        nb.njit(cache=True, fastmath=_FM, error_model="numpy", parallel=True)(par),
    )


# -- random numbers -----------------------------------------------------------------------------


def new_streams(rng: np.random.Generator, n_streams: int) -> np.ndarray:
    """``(n_streams, 4)`` xoshiro256+ states drawn from ``rng`` (never all-zero)."""
    s = rng.integers(
        0, np.iinfo(np.uint64).max, size=(n_streams, 4), dtype=np.uint64, endpoint=True
    )
    s[:, 0] |= np.uint64(1)
    return s


def _zig_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Marsaglia & Tsang (2000) 128-layer ziggurat tables for the standard normal."""
    m1 = 2147483648.0
    dn = tn = 3.442619855899
    vn = 9.91256303526217e-3
    kn = np.zeros(128)
    wn = np.zeros(128)
    fn = np.zeros(128)
    q = vn / math.exp(-0.5 * dn * dn)
    kn[0] = math.floor((dn / q) * m1)
    kn[1] = 0.0
    wn[0] = q / m1
    wn[127] = dn / m1
    fn[0] = 1.0
    fn[127] = math.exp(-0.5 * dn * dn)
    for i in range(126, 0, -1):
        dn = math.sqrt(-2.0 * math.log(vn / dn + math.exp(-0.5 * dn * dn)))
        kn[i + 1] = math.floor((dn / tn) * m1)
        tn = dn
        fn[i] = math.exp(-0.5 * dn * dn)
        wn[i] = dn / m1
    return kn, wn, fn


ZIG_K, ZIG_W, ZIG_F = _zig_tables()
ZIG_R = 3.442619855899
_M7 = np.uint64(127)
_U32 = np.uint64(32)
_I31 = np.int64(2147483648)


@nb.njit(inline="always")
def _xo(s0, s1, s2, s3):
    """One xoshiro256+ step: the new state and a uint64 output."""
    result = s0 + s3
    t = s1 << _U17
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = (s3 << _U45) | (s3 >> _U19)
    return s0, s1, s2, s3, result


@nb.njit(inline="always")
def _u01(r):
    """The top 53 bits of ``r`` as a double in ``[0, 1)``."""
    return np.float64(r >> _U11) * TWO_M53


@_jit
def _next(st):
    """One double in ``[0, 1)`` from the stream ``st`` (a ``(4,)`` uint64 view)."""
    s0, s1, s2, s3, r = _xo(st[0], st[1], st[2], st[3])
    st[0], st[1], st[2], st[3] = s0, s1, s2, s3
    return _u01(r)


@_jit
def draw_chunk(st, n, uni, nrm):
    """The draws of one chunk of ``n`` particles, in the fixed order the step kernel uses.

    Per particle: one 64-bit output for its uniform ``uni[i]`` in ``[0, 1)``, then a standard
    normal ``nrm[i]`` by the ziggurat (layer from the low 7 bits of the next output, magnitude
    from its high 32 bits; the rare rejections draw further outputs).
    """
    kn, wn, fn = ZIG_K, ZIG_W, ZIG_F
    s0, s1, s2, s3 = st[0], st[1], st[2], st[3]
    for i in range(n):
        s0, s1, s2, s3, r = _xo(s0, s1, s2, s3)
        uni[i] = _u01(r)
        s0, s1, s2, s3, r = _xo(s0, s1, s2, s3)
        iz = np.int64(r & _M7)
        hz = np.int64(r >> _U32) - _I31
        if abs(hz) < kn[iz]:
            nrm[i] = hz * wn[iz]
            continue
        while True:  # the ziggurat's slow path (about 1% of draws)
            x = hz * wn[iz]
            if iz == 0:
                while True:
                    s0, s1, s2, s3, r = _xo(s0, s1, s2, s3)
                    x = -math.log(1.0 - _u01(r)) / ZIG_R
                    s0, s1, s2, s3, r = _xo(s0, s1, s2, s3)
                    y = -math.log(1.0 - _u01(r))
                    if y + y >= x * x:
                        break
                x = ZIG_R + x if hz > 0 else -ZIG_R - x
                break
            s0, s1, s2, s3, r = _xo(s0, s1, s2, s3)
            if fn[iz] + _u01(r) * (fn[iz - 1] - fn[iz]) < math.exp(-0.5 * x * x):
                break
            s0, s1, s2, s3, r = _xo(s0, s1, s2, s3)
            iz = np.int64(r & _M7)
            hz = np.int64(r >> _U32) - _I31
            if abs(hz) < kn[iz]:
                x = hz * wn[iz]
                break
        nrm[i] = x
    st[0], st[1], st[2], st[3] = s0, s1, s2, s3


def draws(streams: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``(uniforms, normals)`` one predict step draws for ``n`` particles (advances
    ``streams`` as the step does); tests feed them to the numpy path."""
    uni = np.empty(n)
    nrm = np.empty(n)
    for c in range((n + CHUNK - 1) // CHUNK):
        lo, hi = c * CHUNK, min(n, (c + 1) * CHUNK)
        u = np.empty(hi - lo)
        z = np.empty(hi - lo)
        draw_chunk(streams[c], hi - lo, u, z)
        uni[lo:hi], nrm[lo:hi] = u, z
    return uni, nrm


# -- small building blocks (also exposed for tests) ----------------------------------------------


@_jit
def wrap(a):
    """``(a + pi) % (2 pi) - pi`` with Python's modulo (as :func:`models.frames.wrap_angle`)."""
    return (a + PI) % TWO_PI - PI


@_jit
def log_sum_exp(lw):
    """As :func:`estimators.weights.log_sum_exp`: NaN counts as ``-inf``."""
    m = -np.inf
    for v in lw:
        if v > m:  # NaN compares False
            m = v
    if not (m > -np.inf and m < np.inf):
        return -np.inf if m == -np.inf else m
    s = 0.0
    for v in lw:
        if v > -np.inf:
            s += math.exp(v - m)
    return m + math.log(s)


@_jit
def normalize(lw):
    """As :func:`estimators.weights.normalize`: ``(weights, log-normaliser)``."""
    n = lw.shape[0]
    lse = log_sum_exp(lw)
    w = np.empty(n)
    if not (lse > -np.inf and lse < np.inf):
        w[:] = 1.0 / n
        return w, -np.inf
    s = 0.0
    for i in range(n):
        v = lw[i]
        w[i] = math.exp(v - lse) if v > -np.inf else 0.0
        s += w[i]
    for i in range(n):
        w[i] /= s
    return w, lse


@_jit
def ess(w):
    """``1 / sum(w^2)`` of normalised weights."""
    s = 0.0
    for v in w:
        s += v * v
    return 1.0 / s


@_jit
def cumulative(w):
    """``cumsum(w) / total`` with the last value pinned to 1 (sequential, as numpy's)."""
    n = w.shape[0]
    c = np.empty(n)
    s = 0.0
    for i in range(n):
        s += w[i]
        c[i] = s
    total = c[n - 1]
    for i in range(n):
        c[i] /= total
    c[n - 1] = 1.0
    return c


@_jit
def _search_right(cum, lo, hi, u):
    """Number of entries of ``cum[:hi]`` that are ``<= u``, searching from ``lo``."""
    while lo < hi:
        mid = (lo + hi) >> 1
        if cum[mid] <= u:
            lo = mid + 1
        else:
            hi = mid
    return lo


@_jit
def inverse_cdf(cum, u, out):
    """``out = min(searchsorted(cum, u, side="right"), N - 1)`` for unsorted ``u``."""
    n = cum.shape[0]
    for j in range(u.shape[0]):
        k = _search_right(cum, 0, n, u[j])
        out[j] = k if k < n else n - 1


@_jit
def inverse_cdf_sorted(cum, u, out):
    """:func:`inverse_cdf` for ascending ``u``: one merge, O(N + M)."""
    n = cum.shape[0]
    k = 0
    for j in range(u.shape[0]):
        while k < n and cum[k] <= u[j]:
            k += 1
        out[j] = k if k < n else n - 1


@_jit
def systematic_from(cum, u0, m, out):
    """Systematic ancestors for the offset ``u0``: positions ``(j + u0) / m``."""
    n = cum.shape[0]
    k = 0
    for j in range(m):
        u = (j + u0) / m
        while k < n and cum[k] <= u:
            k += 1
        out[j] = k if k < n else n - 1


@_jit
def residual_counts(w, m):
    """The deterministic part of residual resampling: ``(ancestors, rest, residual weights)``."""
    n = w.shape[0]
    copies = np.empty(n, dtype=np.int64)
    total = 0
    for i in range(n):
        copies[i] = np.int64(math.floor(m * w[i]))
        total += copies[i]
    det = np.empty(total, dtype=np.int64)
    k = 0
    for i in range(n):
        for _ in range(copies[i]):
            det[k] = i
            k += 1
    res = np.empty(n)
    s = 0.0
    for i in range(n):
        r = m * w[i] - copies[i]
        res[i] = r if r > 0.0 else 0.0
        s += res[i]
    if s <= 0.0:
        for i in range(n):
            res[i] = w[i]
        s = 0.0
        for i in range(n):
            s += res[i]
    for i in range(n):
        res[i] /= s
    return det, m - total, res


# -- the fused step -----------------------------------------------------------------------------
#
# A step is two passes over the particles. Pass 1, per chunk: draws, motion, log-likelihood,
# candidate log-weights ``cand``, then the chunk's weights relative to its own maximum
# ``e_i = exp(cand_i - max_c)``, their local cumulative sum ``lc`` and the chunk sums below.
# Chunks are combined with the factors ``f_c = exp(max_c - max)``; the global cumulative weight
# of particle ``i`` in chunk ``c`` is ``(offset_c + f_c lc_i) / total``. Pass 2 resamples by
# output chunk against that cumulative weight and gathers the survivors.

#: Chunk sums: max, S, S2, Sx, Sy, Ssin, Scos, Sxx, Sxy, Syy, St, Sxt, Syt, Stt, max e, where
#: x, y are relative to a reference point and t = wrap(yaw - reference yaw).
NSUM = 15


@nb.njit(inline="always", fastmath=_FM, error_model="numpy")
def _weigh_chunk(P, cand, lc, lo, hi, refx, refy, yref, sums, argmax, c):
    # Chunk-local views indexed from 0: LLVM then knows the indices are non-negative (no
    # wrap-around selects) and vectorises the loops.
    m = hi - lo
    cd = cand[lo:hi]
    lcc = lc[lo:hi]
    px = P[0, lo:hi]
    py = P[1, lo:hi]
    pt = P[2, lo:hi]
    pc = P[3, lo:hi]
    ps = P[4, lo:hi]
    # Chunk maximum and its first index (the max-weight particle: exp is monotonic).
    cm = -np.inf
    bi = 0
    for j in range(m):
        if cd[j] > cm:
            cm = cd[j]
            bi = j
    finite = cm > -np.inf and cm < np.inf
    # Weights relative to the chunk maximum and the chunk sums: no calls and no loop-carried
    # state but the sums, so LLVM vectorises it (vexp is plain arithmetic).
    s = s2 = sx = sy = ss = sc = sxx = sxy = syy = st = sxt = syt = stt = 0.0
    for j in range(m):
        v = cd[j]
        e = vexp(v - cm)
        e = e if (finite and v > -np.inf) else 0.0
        lcc[j] = e
        s += e
        s2 += e * e
        rx = px[j] - refx
        ry = py[j] - refy
        a = pt[j] - yref
        t = a - TWO_PI * np.floor((a + PI) * INV_TWO_PI)
        ex = e * rx
        ey = e * ry
        et = e * t
        sx += ex
        sy += ey
        ss += e * ps[j]
        sc += e * pc[j]
        sxx += ex * rx
        sxy += ex * ry
        syy += ey * ry
        st += et
        sxt += ex * t
        syt += ey * t
        stt += et * t
    # The chunk's running (local) cumulative weight, in place.
    acc = 0.0
    for j in range(m):
        acc += lcc[j]
        lcc[j] = acc
    sums[c, 0] = cm
    sums[c, 1] = s
    sums[c, 2] = s2
    sums[c, 3] = sx
    sums[c, 4] = sy
    sums[c, 5] = ss
    sums[c, 6] = sc
    sums[c, 7] = sxx
    sums[c, 8] = sxy
    sums[c, 9] = syy
    sums[c, 10] = st
    sums[c, 11] = sxt
    sums[c, 12] = syt
    sums[c, 13] = stt
    sums[c, 14] = 1.0 if finite else 0.0  # the chunk's largest relative weight
    argmax[c] = lo + bi


def _predict_weigh(
    P,
    S,
    anc,
    gather,
    lw,
    uniform_lw,
    lw_off,
    cand,
    lc,
    yaw_c,
    vmax,
    sigma_yaw,
    dt,
    rows,
    lm_x,
    lm_y,
    sigma,
    streams,
    refx,
    refy,
    sums,
    argmax,
):
    """Pass 1 with the motion step (eq. 1-2) and ``cand = lw + log p(rows | x)`` (eq. 3-4).

    The moved particles are written to ``P``: from ``S[:, anc]`` when ``gather`` (the last
    resampling's survivors, gathered here chunk by chunk instead of in a pass of their own
    through memory), else from ``P`` itself.
    """
    n = P.shape[1]
    n_chunks = (n + CHUNK - 1) // CHUNK
    k_rows = rows.shape[0]
    inv_var = 1.0 / (sigma * sigma)
    norm = -math.log(TWO_PI * sigma * sigma)
    lw0 = -math.log(n)
    for c in prange(n_chunks):
        lo = c * CHUNK
        hi = min(n, lo + CHUNK)
        m = hi - lo
        uni = np.empty(m)
        nrm = np.empty(m)
        draw_chunk(streams[c], m, uni, nrm)
        px = P[0, lo:hi]
        py = P[1, lo:hi]
        pt = P[2, lo:hi]
        pc = P[3, lo:hi]
        ps = P[4, lo:hi]
        cd = cand[lo:hi]
        lwc = lw[lo:hi]
        ll = lc[lo:hi]
        # Motion (eq. 1-2) and the prior log-weights: vectorised (vsincos is plain arithmetic).
        if gather:
            # The survivors' x, y, cos, sin into chunk-local buffers first (a scalar gather),
            # so the motion loop below reads contiguous memory and stays vectorised.
            ac = anc[lo:hi]
            gx = np.empty(m)
            gy = np.empty(m)
            gc = np.empty(m)
            gs = np.empty(m)
            sx = S[0]
            sy0 = S[1]
            sc0 = S[3]
            ss0 = S[4]
            for j in range(m):
                q = ac[j]
                gx[j] = sx[q]
                gy[j] = sy0[q]
                gc[j] = sc0[q]
                gs[j] = ss0[q]
            for j in range(m):
                speed = vmax * uni[j]
                px[j] = gx[j] + speed * gc[j] * dt
                py[j] = gy[j] + speed * gs[j] * dt
        else:
            for j in range(m):
                speed = vmax * uni[j]
                px[j] = px[j] + speed * pc[j] * dt
                py[j] = py[j] + speed * ps[j] * dt
        for j in range(m):
            a = yaw_c + sigma_yaw * nrm[j]
            yaw = a - TWO_PI * np.floor((a + PI) * INV_TWO_PI)
            pt[j] = yaw
            sy, cy = vsincos(yaw)
            pc[j] = cy
            ps[j] = sy
            if uniform_lw:
                cd[j] = lw0
            else:
                v = lwc[j] - lw_off
                cd[j] = v if v > LOG_TINY else LOG_TINY
        if k_rows > 0:
            # log p(rows | x) (eq. 3-4), summed over the rows first (as the numpy path).
            for j in range(m):
                ll[j] = 0.0
            for r in range(k_rows):
                lx = rows[r, 0]
                ly = rows[r, 1]
                for j in range(m):
                    rx = (lx * ps[j] + ly * pc[j]) - (lm_x - px[j])
                    ry = (-lx * pc[j] + ly * ps[j]) - (lm_y - py[j])
                    ll[j] += norm - 0.5 * (rx * rx + ry * ry) * inv_var
            for j in range(m):
                cd[j] = cd[j] + ll[j]
        _weigh_chunk(P, cand, lc, lo, hi, refx, refy, yaw_c, sums, argmax, c)


def _reweigh(P, lw, uniform_lw, lw_off, cand, lc, yref, refx, refy, sums, argmax):
    """Pass 1 without motion: ``cand`` = the current log-weights (a dropped update)."""
    n = P.shape[1]
    n_chunks = (n + CHUNK - 1) // CHUNK
    lw0 = -math.log(n)
    for c in prange(n_chunks):
        lo = c * CHUNK
        hi = min(n, lo + CHUNK)
        for i in range(lo, hi):
            if uniform_lw:
                cand[i] = lw0
            else:
                v = lw[i] - lw_off
                cand[i] = v if v > LOG_TINY else LOG_TINY
        _weigh_chunk(P, cand, lc, lo, hi, refx, refy, yref, sums, argmax, c)


@_jit
def _gcum(lc, offs, fac, inv_total, n, k):
    """The global cumulative weight of particle ``k`` (the last one pinned to 1)."""
    if k >= n - 1:
        return 1.0
    c = k // CHUNK
    return (offs[c] + fac[c] * lc[k]) * inv_total


@_jit
def _gsearch(lc, offs, fac, inv_total, n, u):
    """``min(#{k : gcum(k) <= u}, n - 1)`` by binary search."""
    lo = 0
    hi = n
    while lo < hi:
        mid = (lo + hi) >> 1
        if _gcum(lc, offs, fac, inv_total, n, mid) <= u:
            lo = mid + 1
        else:
            hi = mid
    return lo if lo < n else n - 1


@_jit
def _global_cumulative(lc, offs, fac, inv_total, n):
    """``lc`` made the global cumulative weight in place (last value pinned to 1)."""
    n_chunks = (n + CHUNK - 1) // CHUNK
    for c in range(n_chunks):
        lo = c * CHUNK
        hi = min(n, lo + CHUNK)
        g = lc[lo:hi]
        o = offs[c]
        f = fac[c]
        for j in range(hi - lo):
            g[j] = (o + f * g[j]) * inv_total
    lc[n - 1] = 1.0


@_jit
def _bucket_table(gc, n, tab):
    """``tab[b] = min(#{k : gc[k] <= b / n}, n - 1)`` for the cumulative weights ``gc``, so a
    draw ``u`` is located from ``tab[floor(u n)]`` in a step or two on average instead of a
    binary search (multinomial draws, residual resampling's remainder)."""
    k = 0
    for b in range(n):
        u = b / n
        while k < n - 1 and gc[k] <= u:
            k += 1
        tab[b] = k


@_jit
def _bucket_search(gc, tab, n, u):
    """``min(#{k : gc[k] <= u}, n - 1)`` from the bucket table (exact: it walks back if
    ``u n`` rounded up into the next bucket)."""
    b = np.int64(u * n)
    b = b if b < n else n - 1
    k = tab[b]
    while k > 0 and gc[k - 1] > u:
        k -= 1
    while k < n - 1 and gc[k] <= u:
        k += 1
    return k


def _resample(lc, offs, fac, inv_total, kind, u0, streams, anc, tab):
    """Pass 2: ancestors per output chunk (systematic offset ``u0``; stratified and
    multinomial draw from the output chunk's stream) into ``anc``; the next motion step
    gathers the survivors (:func:`_predict_weigh`).

    The global cumulative weight is ``(offs[c] + fac[c] lc[k]) / total`` for ``k`` in chunk
    ``c``: the ordered schemes walk it with the chunk's two factors kept at hand, so the
    cumulative weights are never written out (one parallel region per pass, not two).
    """
    n = lc.shape[0]
    n_chunks = (n + CHUNK - 1) // CHUNK
    for c in prange(n_chunks):
        lo = c * CHUNK
        hi = min(n, lo + CHUNK)
        if kind == MULTINOMIAL:  # lc holds the global cumulative (_bucket_table)
            for j in range(lo, hi):
                anc[j] = _bucket_search(lc, tab, n, _next(streams[c]))
        else:
            k = -1
            kc = 0
            kend = 0
            o = 0.0
            f = 0.0
            for j in range(lo, hi):
                off = u0 if kind == SYSTEMATIC else _next(streams[c])
                u = (j + off) / n
                if k < 0:
                    k = _gsearch(lc, offs, fac, inv_total, n, u)
                    kc = k // CHUNK
                    o = offs[kc]
                    f = fac[kc]
                    kend = min(n, (kc + 1) * CHUNK)
                while k < n - 1 and (o + f * lc[k]) * inv_total <= u:
                    k += 1
                    if k == kend and k < n:
                        kc += 1
                        o = offs[kc]
                        f = fac[kc]
                        kend = min(n, kend + CHUNK)
                anc[j] = k


@nb.njit(inline="always", fastmath=_FM, error_model="numpy")
def _gather_chunk(P, Q, anc, lo, hi):
    a = anc[lo:hi]
    for r in range(5):
        src = P[r]
        dst = Q[r, lo:hi]
        for j in range(hi - lo):
            dst[j] = src[a[j]]


def _gather(P, Q, anc):
    n = P.shape[1]
    n_chunks = (n + CHUNK - 1) // CHUNK
    for c in prange(n_chunks):
        _gather_chunk(P, Q, anc, c * CHUNK, min(n, (c + 1) * CHUNK))


_predict_weigh_s, _predict_weigh_p = _jit_pair(_predict_weigh)
_reweigh_s, _reweigh_p = _jit_pair(_reweigh)
_resample_s, _resample_p = _jit_pair(_resample)
_gather_s, _gather_p = _jit_pair(_gather)


def _episode(
    P,
    Q,
    lw,
    cand,
    uniform_lw,
    lw_off,
    streams,
    controls,
    dts,
    row_data,
    row_start,
    k0,
    k1,
    vmax,
    sigma_yaw,
    lm_x,
    lm_y,
    sigma,
    resampler,
    extractor,
    threshold,
    parallel,
    out_mean,
    out_cov,
    out_ess,
    out_ll,
    out_flags,
    stop_on_degenerate,
    radius,
    candidates,
):
    """Steps ``k0 .. k1-1`` of the seed PF on the particles ``P`` ``(5, N)``.

    Returns ``(next step, P, Q, lw, cand, uniform_lw, lw_off)`` (the buffers swap roles).
    The normalised log-weights are ``max(lw - lw_off, log(tiny))`` (``-log N`` if
    ``uniform_lw``). ``out_flags[k]`` bits: 1 resampled, 2 updated, 4 recovered. On a
    degenerate step (every candidate log-weight -inf/NaN) the update is dropped: the weights
    stay as they were and the step is flagged ``recovered``; with ``stop_on_degenerate`` the
    kernel returns after that step so the caller can run a recovery hook before resuming.
    ``radius`` and ``candidates`` are the options of the ``SUBTRACTIVE`` extractor (the pick
    of :func:`estimators._subtractive.pick` on the step's weights ``exp(cand - lse)``).
    """
    n = P.shape[1]
    n_chunks = (n + CHUNK - 1) // CHUNK
    lc = np.empty(n)
    anc = np.empty(n, dtype=np.int64)
    tab = np.empty(n if resampler in (MULTINOMIAL, RESIDUAL) else 1, dtype=np.int64)
    sums = np.empty((n_chunks, NSUM))
    argmax = np.empty(n_chunks, dtype=np.int64)
    offs = np.empty(n_chunks)
    fac = np.empty(n_chunks)
    wsub = np.empty(n if extractor == SUBTRACTIVE else 0)
    k = k0
    pending = False  # anc holds survivors not yet gathered (the next motion step does it)
    while k < k1:
        rows = row_data[row_start[k] : row_start[k + 1]]
        has_rows = rows.shape[0] > 0
        a0 = anc[0] if pending else 0
        refx = P[0, a0]
        refy = P[1, a0]
        yref = controls[k]
        if pending:
            P, Q = Q, P  # the moved survivors go to the spare buffer, read from the old one
        S = Q if pending else P
        if parallel:
            _predict_weigh_p(
                P,
                S,
                anc,
                pending,
                lw,
                uniform_lw,
                lw_off,
                cand,
                lc,
                yref,
                vmax,
                sigma_yaw,
                dts[k],
                rows,
                lm_x,
                lm_y,
                sigma,
                streams,
                refx,
                refy,
                sums,
                argmax,
            )
        else:
            _predict_weigh_s(
                P,
                S,
                anc,
                pending,
                lw,
                uniform_lw,
                lw_off,
                cand,
                lc,
                yref,
                vmax,
                sigma_yaw,
                dts[k],
                rows,
                lm_x,
                lm_y,
                sigma,
                streams,
                refx,
                refy,
                sums,
                argmax,
            )
        pending = False
        m_all = -np.inf
        for c in range(n_chunks):
            if sums[c, 0] > m_all:
                m_all = sums[c, 0]
        flags = 0
        updated = has_rows
        if not (m_all > -np.inf and m_all < np.inf):
            # Degenerate: every candidate log-weight is -inf/NaN. Drop the update; the
            # recovery hook runs in Python when stop_on_degenerate is set.
            flags |= 4
            updated = False
            if parallel:
                _reweigh_p(P, lw, uniform_lw, lw_off, cand, lc, yref, refx, refy, sums, argmax)
            else:
                _reweigh_s(P, lw, uniform_lw, lw_off, cand, lc, yref, refx, refy, sums, argmax)
            m_all = -np.inf
            for c in range(n_chunks):
                if sums[c, 0] > m_all:
                    m_all = sums[c, 0]
        tot = np.zeros(NSUM)
        best = -1.0
        bi = 0
        for c in range(n_chunks):
            f = math.exp(sums[c, 0] - m_all) if sums[c, 0] > -np.inf else 0.0
            fac[c] = f
            offs[c] = tot[1]
            tot[1] += f * sums[c, 1]
            tot[2] += f * f * sums[c, 2]
            for q in range(3, 14):
                tot[q] += f * sums[c, q]
            if f * sums[c, 14] > best:
                best = f * sums[c, 14]
                bi = argmax[c]
        total = tot[1]
        inv = 1.0 / total
        lse = m_all + math.log(total)
        mxr = tot[3] * inv
        myr = tot[4] * inv
        myaw = math.atan2(tot[5] * inv, tot[6] * inv)
        mt = tot[10] * inv
        d = myaw - yref
        d = d - TWO_PI * math.floor((d + PI) / TWO_PI)
        if extractor == MAX_WEIGHT:
            out_mean[k, 0] = P[0, bi]
            out_mean[k, 1] = P[1, bi]
            out_mean[k, 2] = P[2, bi]
        elif extractor == SUBTRACTIVE:
            for i in range(n):
                v = cand[i]
                wsub[i] = vexp(v - lse) if v > -np.inf else 0.0
            j = _subtractive.pick(P[0], P[1], wsub, radius, candidates)
            out_mean[k, 0] = P[0, j]
            out_mean[k, 1] = P[1, j]
            out_mean[k, 2] = P[2, j]
        else:
            out_mean[k, 0] = refx + mxr
            out_mean[k, 1] = refy + myr
            out_mean[k, 2] = myaw
        cxx = tot[7] * inv - mxr * mxr
        cxy = tot[8] * inv - mxr * myr
        cyy = tot[9] * inv - myr * myr
        cxt = tot[11] * inv - mxr * mt
        cyt = tot[12] * inv - myr * mt
        ctt = tot[13] * inv - 2.0 * d * mt + d * d
        out_cov[k, 0, 0] = cxx
        out_cov[k, 0, 1] = cxy
        out_cov[k, 0, 2] = cxt
        out_cov[k, 1, 0] = cxy
        out_cov[k, 1, 1] = cyy
        out_cov[k, 1, 2] = cyt
        out_cov[k, 2, 0] = cxt
        out_cov[k, 2, 1] = cyt
        out_cov[k, 2, 2] = ctt
        sample_size = total * total / tot[2]
        out_ess[k] = sample_size
        out_ll[k] = lse if updated else np.nan
        if updated:
            flags |= 2
            # The update is kept: cand holds the new log-weights (normalised lazily by lse).
            lw, cand = cand, lw
            lw_off = lse
            uniform_lw = False
            if threshold <= 0.0 or sample_size < threshold * n:
                if resampler == RESIDUAL:
                    wn = np.empty(n)
                    for i in range(n):
                        v = lw[i]
                        wn[i] = math.exp(v - m_all) * inv if v > -np.inf else 0.0
                    det, rest, res = residual_counts(wn, n)
                    anc[: det.shape[0]] = det
                    if rest > 0:
                        rc = cumulative(res)
                        _bucket_table(rc, n, tab)
                        st = streams[n_chunks]
                        for j in range(rest):
                            anc[det.shape[0] + j] = _bucket_search(rc, tab, n, _next(st))
                else:
                    u0 = _next(streams[n_chunks]) if resampler == SYSTEMATIC else 0.0
                    if resampler == MULTINOMIAL:
                        _global_cumulative(lc, offs, fac, inv, n)
                        _bucket_table(lc, n, tab)
                    if parallel:
                        _resample_p(lc, offs, fac, inv, resampler, u0, streams, anc, tab)
                    else:
                        _resample_s(lc, offs, fac, inv, resampler, u0, streams, anc, tab)
                pending = True
                uniform_lw = True
                lw_off = 0.0
                flags |= 1
        out_flags[k] = flags
        k += 1
        if (flags & 4) and stop_on_degenerate:
            break
    if pending:  # the caller sees the resampled particles
        if parallel:
            _gather_p(P, Q, anc)
        else:
            _gather_s(P, Q, anc)
        P, Q = Q, P
    return k, P, Q, lw, cand, uniform_lw, lw_off


episode = _jit(_episode)


def cache_ready() -> bool:
    """Whether the episode kernel runs without compiling first: already compiled in this
    process, or its numba cache index exists (``compiled="auto"`` never stalls a short run
    for a first compile of about 30 s; ``python -m estimators._kernels`` builds the cache)."""
    if episode.signatures:
        return True
    try:
        return os.path.exists(episode._cache._cache_file._index_path)
    except AttributeError:  # numba internals moved: assume cold
        return False


_WARM = {"done": False}


def warm() -> float:
    """Compile (or load from the cache) every kernel the PF uses; returns the seconds taken
    (0 once done in this process: the runs of a batched sweep share one warm-up)."""
    import time

    if _WARM["done"]:
        return 0.0
    t0 = time.perf_counter()
    n = 64
    p = np.zeros((5, n))
    p[3] = 1.0
    for parallel in (False, True):
        for resampler in (SYSTEMATIC, RESIDUAL):
            out = (np.zeros((1, 3)), np.zeros((1, 3, 3)), np.zeros(1), np.zeros(1))
            episode(
                p.copy(), np.empty_like(p), np.empty(n), np.empty(n), True, 0.0,
                new_streams(np.random.default_rng(0), 2), np.zeros(1), np.full(1, 0.1),
                np.array([[0.0, 1.0]]), np.array([0, 1], dtype=np.int64), 0, 1, 0.8, 0.02,
                5.0, -5.0, 0.1, resampler, MEAN, 0.0, parallel, *out,
                np.zeros(1, dtype=np.int64), True, 0.3, 64,
            )  # fmt: skip
    _WARM["done"] = True
    return time.perf_counter() - t0


if __name__ == "__main__":
    print(f"pfcompare kernels compiled or loaded in {warm():.1f} s (cache: {cache_ready()})")
