"""Resampling kernels of the compiled engine, and the weight helpers they share.

Recommended import: ``from estimators.compiled import resample``.

They mirror :mod:`estimators.resampling` (``side="right"`` inverse CDF, last cumulative value
pinned to 1) and :mod:`estimators.weights`. Inside a step, chunk ``c`` keeps its weights
relative to its own maximum ``lc`` and two factors, so the global cumulative weight of
particle ``k`` in chunk ``c`` is ``(offs[c] + fac[c] acc[k]) / total``, ``acc`` the chunk's
running sum of ``lc``; resampling writes it out by chunk
(:func:`chunk_cumulative`) with a bucket table over ``[0, 1)`` (:func:`bucket_table`, built
by counting the particles of each bucket, without a search), from which
:func:`bucket_search` locates a draw with four comparisons and no branch in the common case:
O(1) per draw, exactly the ancestors of a binary search, for all four schemes (systematic
and stratified positions, multinomial draws, residual resampling's remainder).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from estimators.compiled.streams import CHUNK, next_uniform
from models.kernels.common import kernel as _jit

# Resampler codes (the names of estimators.resampling).
MULTINOMIAL, STRATIFIED, SYSTEMATIC, RESIDUAL = 0, 1, 2, 3
RESAMPLER_CODES = {
    "multinomial": MULTINOMIAL,
    "stratified": STRATIFIED,
    "systematic": SYSTEMATIC,
    "residual": RESIDUAL,
}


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


@_jit
def chunk_cumulative(lc, offs, fac, inv_total, n, c):
    """Chunk ``c`` of ``lc``, the weights relative to the chunk's maximum, made the global
    cumulative weight in place: the chunk's running sum ``acc``, then
    ``(offs[c] + fac[c] acc) / total``, in one pass."""
    lo = c * CHUNK
    hi = min(n, lo + CHUNK)
    g = lc[lo:hi]
    o = offs[c]
    f = fac[c]
    acc = 0.0
    for j in range(hi - lo):
        acc += g[j]
        g[j] = (o + f * acc) * inv_total


@_jit
def global_cumulative(lc, offs, fac, inv_total, n):
    """``lc`` (relative weights by chunk) made the global cumulative weight in place (last
    value pinned to 1)."""
    for c in range((n + CHUNK - 1) // CHUNK):
        chunk_cumulative(lc, offs, fac, inv_total, n, c)
    lc[n - 1] = 1.0


@_jit
def bucket_chunk(gc, n, lo, hi, tab):
    """Buckets ``lo .. hi-1`` of :func:`bucket_table`: the first particle from a binary
    search, then each particle counted into the bucket after its own and the counts summed
    (no search per bucket: a bucket holds one particle on average, so a walk would mispredict
    a branch per bucket)."""
    k = 0
    top = n - 1
    while k < top:  # the first k < n - 1 whose bucket is >= lo
        mid = (k + top) >> 1
        if np.int64(gc[mid] * n) < lo:
            k = mid + 1
        else:
            top = mid
    first = k
    for b in range(lo, hi):
        tab[b] = 0
    while k < n - 1:
        nxt = np.int64(gc[k] * n) + 1  # the bucket after k's
        if nxt >= hi:
            break
        if nxt > lo:  # always, for ascending gc
            tab[nxt] += 1
        k += 1
    acc = first
    for b in range(lo, hi):
        acc += tab[b]
        tab[b] = acc


@_jit
def bucket_table(gc, n, tab):
    """``tab[b]`` = the number of ``k < n - 1`` with ``floor(gc[k] n) < b``, for the ascending
    cumulative weights ``gc``: the particle where a draw ``u`` of bucket ``b = floor(u n)``
    starts its search (:func:`bucket_search`; multinomial draws, residual resampling's
    remainder)."""
    bucket_chunk(gc, n, 0, n, tab)


_U1 = np.uint64(1)
_U2 = np.uint64(2)
_U3 = np.uint64(3)


@_jit
def bucket_search(gc, tab, n, u):
    """``min(#{k : gc[k] <= u}, n - 1)`` from the bucket table, exactly (whatever the table
    holds: a start outside the answer's window falls back to a walk).

    The answer is ``tab[b]`` plus the number of the bucket's particles at or below ``u``:
    usually fewer than four, counted from four comparisons added up (no branch to mispredict;
    unsigned indices, so no negative-index wrap). A start past the answer (``u n`` rounded up
    into the next bucket) or four particles at or below ``u`` walk instead.
    """
    b = np.int64(u * n)
    b = b if b < n else n - 1
    k = tab[np.uint64(b)]
    if k + 4 < n and (k == 0 or gc[np.uint64(k - 1)] <= u):
        ku = np.uint64(k)
        c = (np.int64(gc[ku] <= u) + np.int64(gc[ku + _U1] <= u)) + (
            np.int64(gc[ku + _U2] <= u) + np.int64(gc[ku + _U3] <= u)
        )
        if c < 4:
            return k + c
        k += 4
    while k > 0 and gc[k - 1] > u:
        k -= 1
    while k < n - 1 and gc[k] <= u:
        k += 1
    return k


def multinomial_tables(lc, offs, fac, inv_total, tab):
    """:func:`global_cumulative` and :func:`bucket_table` by chunk (in parallel in the
    parallel variant): ``lc`` becomes the global cumulative weight, then each chunk of buckets
    is counted by :func:`bucket_chunk` (the same table)."""
    n = lc.shape[0]
    n_chunks = (n + CHUNK - 1) // CHUNK
    for c in prange(n_chunks):
        chunk_cumulative(lc, offs, fac, inv_total, n, c)
    lc[n - 1] = 1.0
    for c in prange(n_chunks):
        lo = c * CHUNK
        bucket_chunk(lc, n, lo, min(n, lo + CHUNK), tab)


def resample_pass(lc, offs, fac, inv_total, kind, u0, streams, anc, tab):
    """Pass 2: ancestors per output chunk into ``anc`` (systematic: the offset ``u0``;
    stratified and multinomial: draws from the output chunk's stream), each located by
    :func:`bucket_search` in the global cumulative weight ``lc`` and its bucket table
    (:func:`multinomial_tables`). The next motion step gathers the survivors
    (:func:`estimators.compiled.step.predict_weigh`).

    Output ``j`` of systematic and stratified resampling lies in bucket ``j``: its table entry
    is read in order, and its search costs no mispredicted branch, where a merge of the sorted
    positions with the cumulative weight would mispredict about once per particle.
    """
    n = lc.shape[0]
    n_chunks = (n + CHUNK - 1) // CHUNK
    for c in prange(n_chunks):
        lo = c * CHUNK
        hi = min(n, lo + CHUNK)
        if kind == MULTINOMIAL:
            for j in range(lo, hi):
                anc[j] = bucket_search(lc, tab, n, next_uniform(streams[c]))
        elif kind == SYSTEMATIC:
            for j in range(lo, hi):
                anc[j] = bucket_search(lc, tab, n, (j + u0) / n)
        else:
            for j in range(lo, hi):
                anc[j] = bucket_search(lc, tab, n, (j + next_uniform(streams[c])) / n)
