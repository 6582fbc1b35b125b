"""The compiled particle-filter step and episode, generic over the models' kernels.

Recommended import: ``from estimators.compiled import step`` (used by
:class:`estimators.compiled.filter.CompiledParticleFilter`).

A step is two passes over the particles, both cut into the chunks of
:mod:`estimators.compiled.streams`:

1. per chunk (:func:`predict_weigh`): the chunk's draws, the motion kernel (gathering the last
   resampling's survivors on the way, so resampling never copies the cloud in a pass of its
   own; only the rows the motion kernel reads, ``Settings.gather_rows`` from
   :mod:`models.kernels.table`, since each row is a random-access copy after multinomial
   resampling), the candidate log-weights ``cand = lw + sum over rows of log p(row | x)`` (the
   likelihood kernel, one row at a time), then the chunk's weights relative to its own
   maximum (into ``lc``) and the chunk sums of :class:`Geometry`'s named columns
   (:func:`weigh_chunk`). Combining the chunk sums in order gives the log-normaliser, the
   ESS, the weighted mean and covariance, and the max-weight particle, with no further pass;
2. resampling: the global cumulative weight and its bucket table, built by chunk (in
   parallel), then the ancestors by output chunk (:mod:`estimators.compiled.resample`); the
   next step's first pass gathers the survivors.

Mean and covariance come from sums of residuals ``r = x - ref`` about a reference point, the
previous step's weighted mean (``ref``, kept with the particles), angle residuals wrapped:
``mean = ref + E[r]`` (an angle: ``atan2`` of the weighted sines and cosines, as
:meth:`models.base.StateSpace.weighted_mean`) and
``cov_ab = E[r_a r_b] - d_a E[r_b] - d_b E[r_a] + d_a d_b`` with ``d = mean - ref``
(wrapped). That is :meth:`models.base.StateSpace.weighted_cov`'s wrapped residual about the
mean whenever the cloud's angles lie within pi of the reference, which a tracking cloud does.

Serial and parallel: every pass is compiled twice from the same source, a serial version
(small ``N``, where thread start-up costs more than it saves) and a ``parallel=True`` one,
and the episode twice, each calling its own passes, so a run compiles only the one it uses.
Both give bit-identical results: reductions are done per chunk, then over chunks in order
(with the linearised proposal on they agree to round-off, about 1e-12, not bit for bit).

Plain and full: numba types and compiles every function a kernel can call, taken branch or
not, so the kernels of the robustness techniques (:mod:`estimators.compiled.techniques`) would
add about a quarter to the compile time of every run. :func:`episode` builds a plain engine,
with those kernels bound to no-ops, for filters that use none of them, and the full engine for
the others (:attr:`estimators.compiled.filter.CompiledParticleFilter._techniques` chooses).

Vectorisation: the per-particle loops run over chunk-local views indexed from 0 (so LLVM sees
non-negative indices) and call only :func:`models.kernels.vmath.vexp` and
:func:`~models.kernels.vmath.vsincos`, branch-free ``exp`` and ``sincos`` (numba's
``math.exp``/``math.sin`` are libm calls, one element at a time: PyPI's llvmlite has no
SVML).
"""

from __future__ import annotations

import math
import types
from typing import Any, NamedTuple

import numba as nb
import numpy as np
from numba import prange
from numba.core.errors import TypingError
from numba.extending import overload

from estimators.compiled import cache, subtractive
from estimators.compiled import resample as rs
from estimators.compiled.dispatch import motion_draws, motion_prepare, motion_sample, row_loglik
from estimators.compiled.proposal import propose, step_noise
from estimators.compiled.streams import CHUNK, draw_chunk, next_uniform
from estimators.compiled.techniques import (
    jitter_chunk,
    kld_ancestors,
    regularise_resampled,
    reset_probe,
    reset_trigger,
)
from models.kernels.common import INV_TWO_PI, PI, TWO_PI
from models.kernels.table import STEP_VALUES
from models.kernels.vmath import KERNEL_FASTMATH, vexp, vsincos

# Concurrent processes (a parallel sweep) may save specialisations into one cache index.
cache.lock_index_updates()

#: ``N`` from which the parallel passes are used (below it, the serial ones).
PARALLEL_MIN = 16_384

LOG_TINY = float(np.log(np.finfo(float).tiny))


class MaxWeight(NamedTuple):
    """The extractor :func:`estimators.extraction.max_weight` (first index on ties)."""

    unused: float = 0.0


class Mean(NamedTuple):
    """The extractor :func:`estimators.extraction.mean` (circular for the angles)."""

    unused: float = 0.0


class Subtractive(NamedTuple):
    """The extractor :func:`estimators.extraction.subtractive` (the fast method,
    :func:`estimators.compiled.subtractive.pick`)."""

    radius: float
    candidates: int


#: The extractor records by extractor name. The extractor is a record, like the models, so a
#: run compiles only its own (subtractive clustering alone takes longer to compile than the
#: rest of the engine).
EXTRACTORS: dict[str, type] = {"max_weight": MaxWeight, "mean": Mean, "subtractive": Subtractive}

# Step flags (Outputs.flags).
FLAG_RESAMPLED, FLAG_UPDATED, FLAG_RECOVERED, FLAG_INJECT = 1, 2, 4, 8
#: Resetting's test fired: the kernel returned after the step's first pass, before its update.
FLAG_RESET = 16
#: KLD-sampling drew ``Scratch.kld_count`` ancestors: the kernel returned without gathering.
FLAG_KLD = 32
#: Tempering is needed (the update would drop the ESS below its target): the kernel returned
#: after the step's first pass, before its update.
FLAG_TEMPER = 64
#: The step drew its particles from the linearised proposal (``Scratch.corr`` holds their
#: weight corrections, ``Scratch.tmpl`` resetting's templates when it needs them).
FLAG_PROPOSED = 128

# Chunk sums, by column: the chunk's largest candidate log-weight, the sum of its weights
# relative to that maximum and of their squares, 1 if the chunk has a finite weight (its
# largest relative weight), then the named blocks of Geometry (first moments of the residuals,
# sine and cosine sums of the angles, second moments).
COL_MAX, COL_TOTAL, COL_TOTAL_SQ, COL_BEST, COL_FIRST = 0, 1, 2, 3, 4

_FM = KERNEL_FASTMATH


class Geometry(NamedTuple):
    """The state layout the engine needs (from the state space), and the sum columns."""

    d: int  #: state dimension
    ix: int
    iy: int
    iyaw: int
    icos: int  #: row of cos(yaw) (= d)
    isin: int  #: row of sin(yaw) (= d + 1)
    angles: np.ndarray  #: (A,) int64 angle dimensions
    is_angle: np.ndarray  #: (d,) int64 flags
    col_trig: int  #: column of the first angle's weighted sine sum (its cosine: + 1)
    col_second: int  #: first of the d (d + 1) / 2 second moments (a <= b, row-major)
    width: int  #: columns of the chunk sums


def geometry(d: int, pose: tuple[int, int, int], angles: tuple[int, ...]) -> Geometry:
    """The :class:`Geometry` of a ``d``-dimensional state space."""
    is_angle = np.zeros(d, dtype=np.int64)
    is_angle[list(angles)] = 1
    col_trig = COL_FIRST + d
    col_second = col_trig + 2 * len(angles)
    return Geometry(
        d=d,
        ix=pose[0],
        iy=pose[1],
        iyaw=pose[2],
        icos=d,
        isin=d + 1,
        angles=np.array(angles, dtype=np.int64),
        is_angle=is_angle,
        col_trig=col_trig,
        col_second=col_second,
        width=col_second + d * (d + 1) // 2,
    )


class Settings(NamedTuple):
    """The resampler, extractor and step options of one filter."""

    resampler: int  #: estimators.compiled.resample.RESAMPLER_CODES
    threshold: float  #: <= 0: resample after every update, else when ESS < threshold N
    uniforms: int  #: draws per particle of the motion kernel
    normals: int
    stop_on_degenerate: bool  #: return after a degenerate step (the recovery hook)
    inject: bool  #: track augmented MCL's averages; return after a step that injects
    alpha_slow: float
    alpha_fast: float
    min_drop: float  #: nats
    reg_h: float  #: regularisation's bandwidth h (0: off; estimators.compiled.techniques)
    reg_dims: np.ndarray  #: (k,) int64 state dimensions the kernel jitters
    reset: bool  #: resetting's per-update test (estimators.compiled.techniques)
    reset_threshold: float  #: nats
    heading_std: float  #: rad
    average_drop: float  #: nats; <= 0: the per-step threshold only
    reset_alpha_fast: float
    reset_alpha_slow: float
    kld: bool  #: KLD-sampling's resampling (estimators.compiled.techniques.kld_ancestors)
    kld_bins: np.ndarray  #: (3,) bin widths over x, y, yaw
    kld_min: int
    kld_max: int
    kld_batch: int
    kld_epsilon: float
    kld_z: float  #: the 1 - delta normal quantile
    temper_fraction: float  #: tempering's ESS target as a fraction of N (0: off)
    proposal: bool  #: the linearised proposal (estimators.compiled.proposal)
    fd_step: float  #: its finite-difference step
    templates: bool  #: with it, also draw resetting's templates from the motion model
    gather_rows: np.ndarray  #: (k,) int64 rows of the survivors the motion kernel reads


class Inputs(NamedTuple):
    """An episode's steps as ragged arrays: step ``k`` has ``ctrl_data[ctrl_start[k]:
    ctrl_start[k + 1]]`` and ``row_data[row_start[k]:row_start[k + 1]]``."""

    ctrl_data: np.ndarray
    ctrl_start: np.ndarray
    dts: np.ndarray
    row_data: np.ndarray
    row_start: np.ndarray


class Outputs(NamedTuple):
    """Per-step outputs (``T`` steps)."""

    means: np.ndarray  #: (T, d)
    covs: np.ndarray  #: (T, d, d)
    ess: np.ndarray
    ll: np.ndarray
    flags: np.ndarray  #: int64 FLAG_* bits


class Buffers(NamedTuple):
    """The particle state the kernels read and write (see the filter's EngineState)."""

    P: np.ndarray  #: (d + 2, N) particles
    Q: np.ndarray  #: spare buffer of P's shape
    lw: np.ndarray  #: (N,) log-weights, normalised as max(lw - lw_off, log tiny)
    cand: np.ndarray  #: (N,) spare
    streams: np.ndarray  #: (chunks + 1, 4) uint64
    ref: np.ndarray  #: (d,) reference point of the sums (the last weighted mean)
    avg: np.ndarray  #: (2,) augmented MCL's slow and fast log-likelihood averages (NaN: none)


@nb.njit(inline="always")
def _first_max(cd, m):
    """``(max, first index of it)`` of ``cd[:m]`` over the values above ``-inf`` (NaN never
    counts; ``(-inf, 0)`` if none): four running maxima over interleaved entries, so four
    comparisons are in flight instead of one chain, then the largest, the lowest index on
    ties (the serial scan's answer)."""
    c0 = c1 = c2 = c3 = -np.inf
    b0 = b1 = b2 = b3 = 0
    m4 = m - m % 4
    for j in range(0, m4, 4):
        v0 = cd[j]
        v1 = cd[j + 1]
        v2 = cd[j + 2]
        v3 = cd[j + 3]
        if v0 > c0:
            c0 = v0
            b0 = j
        if v1 > c1:
            c1 = v1
            b1 = j + 1
        if v2 > c2:
            c2 = v2
            b2 = j + 2
        if v3 > c3:
            c3 = v3
            b3 = j + 3
    for j in range(m4, m):  # after every entry of lane 0, so its first maximum stays first
        if cd[j] > c0:
            c0 = cd[j]
            b0 = j
    cm = max(max(c0, c1), max(c2, c3))
    bi = m
    if c0 == cm:
        bi = b0
    if c1 == cm and b1 < bi:
        bi = b1
    if c2 == cm and b2 < bi:
        bi = b2
    if c3 == cm and b3 < bi:
        bi = b3
    return cm, bi


@nb.njit(cache=True, fastmath=_FM, error_model="numpy")
def weigh_chunk(P, geo, cand, lc, lo, hi, ref, sums, argmax, c):
    """The chunk's maximum, weights relative to it (into ``lc``; the resampling makes them
    cumulative, :func:`estimators.compiled.resample.chunk_cumulative`) and sums."""
    m = hi - lo
    cd = cand[lo:hi]
    e = lc[lo:hi]
    cm, bi = _first_max(cd, m)
    finite = cm > -np.inf and cm < np.inf
    s = 0.0
    s2 = 0.0
    for j in range(m):
        v = cd[j]
        x = vexp(v - cm)
        x = x if (finite and v > -np.inf) else 0.0
        e[j] = x
        s += x
        s2 += x * x
    d = geo.d
    r = np.empty((d, m))
    for a in range(d):
        xa = P[a, lo:hi]
        ra = r[a]
        o = ref[a]
        q = 0.0
        if geo.is_angle[a]:
            for j in range(m):
                t = xa[j] - o
                t = t - TWO_PI * np.floor((t + PI) * INV_TWO_PI)
                ra[j] = t
                q += e[j] * t
        else:
            for j in range(m):
                t = xa[j] - o
                ra[j] = t
                q += e[j] * t
        sums[c, COL_FIRST + a] = q
    for k in range(geo.angles.shape[0]):
        a = geo.angles[k]
        ssum = 0.0
        csum = 0.0
        if a == geo.iyaw:
            ps = P[geo.isin, lo:hi]
            pc = P[geo.icos, lo:hi]
            for j in range(m):
                ssum += e[j] * ps[j]
                csum += e[j] * pc[j]
        else:
            xa = P[a, lo:hi]
            for j in range(m):
                sn, cs = vsincos(xa[j])
                ssum += e[j] * sn
                csum += e[j] * cs
        sums[c, geo.col_trig + 2 * k] = ssum
        sums[c, geo.col_trig + 2 * k + 1] = csum
    # Second moments: e r_a once per a, then one multiply-add per element and pair.
    col = geo.col_second
    er = np.empty(m)
    for a in range(d):
        ra = r[a]
        for j in range(m):
            er[j] = e[j] * ra[j]
        for b in range(a, d):
            rb = r[b]
            q = 0.0
            for j in range(m):
                q += er[j] * rb[j]
            sums[c, col] = q
            col += 1
    sums[c, COL_MAX] = cm
    sums[c, COL_TOTAL] = s
    sums[c, COL_TOTAL_SQ] = s2
    sums[c, COL_BEST] = 1.0 if finite else 0.0
    argmax[c] = lo + bi


def predict_weigh(
    mrec, qrec, lrec, geo, sv, rows, P, S, anc, gather, lw, uniform_lw, lw_off, cand, lc, ref,
    streams, sums, argmax, nu, nz, jitter, dims, root, grows, prop, qn, qchol, fd_step, corr,
    tmpl, templates,
):  # fmt: skip
    """Pass 1: draws, motion (from ``S[grows][:, anc]`` when ``gather``, else ``P`` in place;
    every row, first moved by regularisation's kernel ``root``, when ``jitter``), prior
    log-weights, the rows' log-likelihood, the chunk sums. With ``prop`` the particles come
    from the linearised proposal (``qn``, ``qchol``: the step's motion noise and its factor;
    the corrections into ``corr`` are added to the log-likelihood), and with ``templates``
    motion-model draws go into ``tmpl`` too (resetting's templates); the chunk then draws
    ``d`` normals per particle for the proposal, then the motion's for the templates."""
    n = P.shape[1]
    rows_n = P.shape[0]
    chunks = (n + CHUNK - 1) // CHUNK
    k_rows = rows.shape[0]
    lw0 = -math.log(n)
    d = geo.d
    for c in prange(chunks):
        lo = c * CHUNK
        hi = min(n, lo + CHUNK)
        m = hi - lo
        U = np.empty((nu if (templates or not prop) else 0, m))
        Z = np.empty(((d + (nz if templates else 0)) if prop else nz, m))
        if gather:
            G = np.empty((rows_n, m))
            ac = anc[lo:hi]
            # The motion's rows only; every row when jittered (the jitter reads and rewrites
            # the jittered dimensions and the yaw's cos/sin).
            n_gather = rows_n if jitter else grows.shape[0]
            for q in range(n_gather):
                r = q if jitter else grows[q]
                src = S[r]
                g = G[r]
                for j in range(m):
                    g[j] = src[ac[j]]
            if jitter:
                jitter_chunk(G, 0, m, geo, dims, root, streams[c])
            if prop:
                draw_chunk(streams[c], m, U, Z)
                if templates:
                    motion_sample(mrec, sv, G, 0, tmpl, lo, m, U, Z[d:])
                propose(mrec, qrec, geo, sv, qn, qchol, rows, G, 0, P, lo, m, Z, fd_step, corr)
            else:
                motion_draws(mrec, streams[c], m, U, Z)
                motion_sample(mrec, sv, G, 0, P, lo, m, U, Z)
        else:
            if prop:
                draw_chunk(streams[c], m, U, Z)
                if templates:
                    motion_sample(mrec, sv, P, lo, tmpl, lo, m, U, Z[d:])
                propose(mrec, qrec, geo, sv, qn, qchol, rows, P, lo, P, lo, m, Z, fd_step, corr)
            else:
                motion_draws(mrec, streams[c], m, U, Z)
                motion_sample(mrec, sv, P, lo, P, lo, m, U, Z)
        cd = cand[lo:hi]
        lwc = lw[lo:hi]
        ll = lc[lo:hi]  # the rows' log-likelihood, summed (lc's first use in the step)
        if k_rows > 0:
            row_loglik(lrec, qrec, rows[0], P, lo, m, ll)
            if k_rows > 1:
                tmp = np.empty(m)
                for r in range(1, k_rows):
                    row_loglik(lrec, qrec, rows[r], P, lo, m, tmp)
                    for j in range(m):
                        ll[j] += tmp[j]
            if prop:
                cr = corr[lo:hi]
                for j in range(m):
                    ll[j] += cr[j]
        for j in range(m):
            if uniform_lw:
                v = lw0
            else:
                v = lwc[j] - lw_off
                v = v if v > LOG_TINY else LOG_TINY
            cd[j] = v + ll[j] if k_rows > 0 else v
        weigh_chunk(P, geo, cand, lc, lo, hi, ref, sums, argmax, c)


def reweigh(P, geo, lw, uniform_lw, lw_off, cand, lc, ref, sums, argmax):
    """Pass 1 without motion: ``cand`` = the current log-weights (a dropped update)."""
    n = P.shape[1]
    chunks = (n + CHUNK - 1) // CHUNK
    lw0 = -math.log(n)
    for c in prange(chunks):
        lo = c * CHUNK
        hi = min(n, lo + CHUNK)
        for i in range(lo, hi):
            if uniform_lw:
                cand[i] = lw0
            else:
                v = lw[i] - lw_off
                cand[i] = v if v > LOG_TINY else LOG_TINY
        weigh_chunk(P, geo, cand, lc, lo, hi, ref, sums, argmax, c)


def gather(P, Q, anc, geo, jitter, dims, root, streams):
    """``Q[:, j] = P[:, anc[j]]`` (the resampled particles, for the caller to see), moved by
    regularisation's kernel ``root`` when ``jitter`` (the draws :func:`predict_weigh` would
    make, so a run does not depend on where a compiled call ends)."""
    n = P.shape[1]
    rows_n = P.shape[0]
    chunks = (n + CHUNK - 1) // CHUNK
    for c in prange(chunks):
        lo = c * CHUNK
        hi = min(n, lo + CHUNK)
        a = anc[lo:hi]
        for r in range(rows_n):
            src = P[r]
            dst = Q[r, lo:hi]
            for j in range(hi - lo):
                dst[j] = src[a[j]]
        if jitter:
            jitter_chunk(Q, lo, hi - lo, geo, dims, root, streams[c])


def _variant(fn: Any, suffix: str, parallel: bool, **bind: Any) -> Any:
    """``fn`` compiled under another qualified name (numba's cache is keyed by it), with some
    of its global names bound to other functions (the passes of the same variant)."""
    g = dict(fn.__globals__)
    g.update(bind)
    f = types.FunctionType(fn.__code__, g, fn.__name__ + suffix)
    f.__qualname__ = fn.__qualname__ + suffix
    f.__doc__ = fn.__doc__
    return nb.njit(cache=True, fastmath=_FM, error_model="numpy", parallel=parallel)(f)


class Scratch(NamedTuple):
    """Working arrays of a step, allocated once per filter (see :func:`scratch`)."""

    lc: np.ndarray  #: (N,) the rows' log-likelihood, then relative weights, then cumulative
    anc: np.ndarray  #: (N,) int64 ancestors
    tab: np.ndarray  #: (N,) int64 bucket table of multinomial/residual resampling
    wsub: np.ndarray  #: (N,) weights for subtractive clustering
    sums: np.ndarray  #: (chunks, width) chunk sums
    argmax: np.ndarray  #: (chunks,) int64 each chunk's max-weight particle
    offs: np.ndarray  #: (chunks,) cumulative weight before each chunk
    fac: np.ndarray  #: (chunks,) each chunk's scale factor
    tot: np.ndarray  #: (width,) the combined sums
    sv: np.ndarray  #: (STEP_VALUES,) the motion kernel's per-step values
    root: np.ndarray  #: (d, d) regularisation's kernel root h D (its leading k x k block)
    rooted: np.ndarray  #: (1,) int64: 1 while resampled survivors wait for their jitter
    probe: np.ndarray  #: (d + 2, probe) resetting's probe states
    reset_avg: np.ndarray  #: (3,) resetting's short- and long-term averages, their count
    kld_keys: np.ndarray  #: (H, 3) int64 KLD-sampling's table of occupied bins
    kld_used: np.ndarray  #: (H,) uint8 its occupied slots
    kld_count: np.ndarray  #: (1,) int64 the count KLD-sampling drew
    er: np.ndarray  #: (d,) E[r]
    dl: np.ndarray  #: (d,) mean - ref (wrapped for angles)
    mean: np.ndarray  #: (d,) the weighted mean
    q: np.ndarray  #: (d, d) the step's motion noise covariance (the proposal's)
    qchol: np.ndarray  #: (d, d) its Cholesky factor
    corr: np.ndarray  #: (N,) the proposal's weight corrections of the step
    tmpl: np.ndarray  #: (d + 2, N) resetting's templates of a proposal step ((d + 2, 1): none)


def scratch(
    n: int, geo: Geometry, probe: int = 1, kld_max: int = 0, templates: bool = False
) -> Scratch:
    """The :class:`Scratch` of ``n`` particles (``probe`` probe states; room for
    ``kld_max`` ancestors and their bins; resetting's templates of a proposal step if
    ``templates``)."""
    table = 2
    while table < 2 * kld_max:
        table *= 2
    chunks = (n + CHUNK - 1) // CHUNK
    return Scratch(
        lc=np.empty(n),
        anc=np.zeros(max(n, kld_max), dtype=np.int64),
        tab=np.empty(n, dtype=np.int64),
        wsub=np.empty(n),
        sums=np.empty((chunks, geo.width)),
        argmax=np.empty(chunks, dtype=np.int64),
        offs=np.empty(chunks),
        fac=np.empty(chunks),
        tot=np.empty(geo.width),
        sv=np.zeros(STEP_VALUES),
        root=np.zeros((geo.d, geo.d)),
        rooted=np.zeros(1, dtype=np.int64),
        probe=np.zeros((geo.d + 2, probe)),
        reset_avg=np.array([np.nan, np.nan, 0.0]),
        kld_keys=np.zeros((table, 3), dtype=np.int64),
        kld_used=np.zeros(table, dtype=np.uint8),
        kld_count=np.zeros(1, dtype=np.int64),
        er=np.empty(geo.d),
        dl=np.empty(geo.d),
        mean=np.empty(geo.d),
        q=np.zeros((geo.d, geo.d)),
        qchol=np.zeros((geo.d, geo.d)),
        corr=np.zeros(n),
        tmpl=np.zeros((geo.d + 2, n if templates else 1)),
    )


# The passes the step calls: bound to the serial or the parallel versions by _variant.
PREDICT_WEIGH: Any = None
REWEIGH: Any = None
RESAMPLE: Any = None
TABLES: Any = None
GATHER: Any = None
FINISH: Any = None


def extract(
    ext: Any, P: Any, geo: Any, cand: Any, lse: Any, bi: Any, mean: Any, wsub: Any, est: Any
) -> None:
    """The step's estimate into ``est`` by the extractor record ``ext``: the particle ``bi``
    (max weight), ``mean``, or subtractive clustering on the weights ``exp(cand - lse)``."""
    raise NotImplementedError("called from compiled code only")


@overload(extract)
def _extract(ext, P, geo, cand, lse, bi, mean, wsub, est):
    kind = getattr(ext, "instance_class", None)
    if kind is MaxWeight:

        def max_weight(ext, P, geo, cand, lse, bi, mean, wsub, est):
            for a in range(geo.d):
                est[a] = P[a, bi]

        return max_weight
    if kind is Mean:

        def weighted_mean(ext, P, geo, cand, lse, bi, mean, wsub, est):
            for a in range(geo.d):
                est[a] = mean[a]

        return weighted_mean
    if kind is Subtractive:
        pick = subtractive.pick

        def clustering(ext, P, geo, cand, lse, bi, mean, wsub, est):
            n = P.shape[1]
            for i in range(n):
                v = cand[i]
                wsub[i] = vexp(v - lse) if v > -np.inf else 0.0
            j = pick(P[geo.ix], P[geo.iy], wsub, ext.radius, ext.candidates)
            for a in range(geo.d):
                est[a] = P[a, j]

        return clustering
    raise TypingError(f"no extractor kernel for {kind!r}")


def _finish(geo, cfg, ext, P, lw, cand, streams, ref, avg, w, out, k, has_rows, uniform_lw, lw_off):
    """Everything of step ``k`` after pass 1 (no model in it, so it is compiled once for every
    model): the degenerate check, the combined sums, the estimate, the covariance, the ESS,
    the update and the resampling. Returns ``(flags, uniform_lw, lw_off)``; when the update
    is kept (``FLAG_UPDATED``) the caller swaps ``lw`` and ``cand``; when ``FLAG_RESAMPLED``,
    ``w.anc`` holds the survivors (the next pass 1 gathers them)."""
    n = P.shape[1]
    d = geo.d
    chunks = (n + CHUNK - 1) // CHUNK
    resampler = cfg.resampler
    sums = w.sums
    tot = w.tot
    er = w.er
    dl = w.dl
    mean = w.mean
    anc = w.anc
    lc = w.lc
    m_all = _chunks_max(sums, chunks)
    flags = 0
    updated = has_rows
    if not (m_all > -np.inf and m_all < np.inf):
        # Degenerate: every candidate log-weight is -inf/NaN. Drop the update.
        flags |= FLAG_RECOVERED
        updated = False
        REWEIGH(P, geo, lw, uniform_lw, lw_off, cand, lc, ref, sums, w.argmax)
        m_all = _chunks_max(sums, chunks)
    for q in range(geo.width):
        tot[q] = 0.0
    best = -1.0
    bi = 0
    for c in range(chunks):
        f = math.exp(sums[c, COL_MAX] - m_all) if sums[c, COL_MAX] > -np.inf else 0.0
        w.fac[c] = f
        w.offs[c] = tot[COL_TOTAL]
        tot[COL_TOTAL] += f * sums[c, COL_TOTAL]
        tot[COL_TOTAL_SQ] += f * f * sums[c, COL_TOTAL_SQ]
        for q in range(COL_FIRST, geo.width):
            tot[q] += f * sums[c, q]
        if f * sums[c, COL_BEST] > best:
            best = f * sums[c, COL_BEST]
            bi = w.argmax[c]
    total = tot[COL_TOTAL]
    inv = 1.0 / total
    lse = m_all + math.log(total)
    for a in range(d):
        er[a] = tot[COL_FIRST + a] * inv
        mean[a] = ref[a] + er[a]
        dl[a] = er[a]
    for q in range(geo.angles.shape[0]):
        a = geo.angles[q]
        circ = math.atan2(tot[geo.col_trig + 2 * q] * inv, tot[geo.col_trig + 2 * q + 1] * inv)
        mean[a] = circ
        t = circ - ref[a]
        dl[a] = t - TWO_PI * math.floor((t + PI) / TWO_PI)
    extract(ext, P, geo, cand, lse, bi, mean, w.wsub, out.means[k])
    col = geo.col_second
    for a in range(d):
        for b in range(a, d):
            v = tot[col] * inv - dl[a] * er[b] - dl[b] * er[a] + dl[a] * dl[b]
            out.covs[k, a, b] = v
            out.covs[k, b, a] = v
            col += 1
    for a in range(d):
        ref[a] = mean[a]
    sample_size = total * total / tot[COL_TOTAL_SQ]
    out.ess[k] = sample_size
    out.ll[k] = lse if updated else np.nan
    if updated:
        flags |= FLAG_UPDATED
        # The update is kept: cand holds the new log-weights (normalised lazily by lse).
        new_lw = cand
        lw_off = lse
        uniform_lw = False
        if cfg.threshold <= 0.0 or sample_size < cfg.threshold * n:
            tab = w.tab
            if cfg.kld:
                TABLES(lc, w.offs, w.fac, inv, tab)
                w.kld_count[0] = kld_ancestors(
                    P, geo, cfg, lc, tab, streams[chunks], anc, w.kld_keys, w.kld_used
                )
                flags |= FLAG_KLD
            elif resampler == rs.RESIDUAL:
                wn = np.empty(n)
                for i in range(n):
                    v = new_lw[i]
                    wn[i] = math.exp(v - m_all) * inv if v > -np.inf else 0.0
                det, rest, res = rs.residual_counts(wn, n)
                for j in range(det.shape[0]):
                    anc[j] = det[j]
                if rest > 0:
                    rc = rs.cumulative(res)
                    rs.bucket_table(rc, n, tab)
                    st = streams[chunks]
                    for j in range(rest):
                        anc[det.shape[0] + j] = rs.bucket_search(rc, tab, n, next_uniform(st))
            else:
                u0 = next_uniform(streams[chunks]) if resampler == rs.SYSTEMATIC else 0.0
                TABLES(lc, w.offs, w.fac, inv, tab)
                RESAMPLE(lc, w.offs, w.fac, inv, resampler, u0, streams, anc, tab)
            uniform_lw = True
            lw_off = 0.0
            flags |= FLAG_RESAMPLED
            if cfg.reg_h > 0.0:
                regularise_resampled(out.covs[k], cfg.reg_dims, cfg.reg_h, w.root, w.rooted)
        if cfg.inject:
            # Augmented MCL (estimators.recovery.Recovery.after_update): the averages of the
            # update's log-likelihood; the caller injects after a resampling while the
            # short-term one is min_drop below the long-term one.
            if avg[0] == avg[0]:
                avg[0] += cfg.alpha_slow * (lse - avg[0])
                avg[1] += cfg.alpha_fast * (lse - avg[1])
            else:
                avg[0] = lse
                avg[1] = lse
            if (flags & FLAG_RESAMPLED) and avg[0] - avg[1] > cfg.min_drop:
                flags |= FLAG_INJECT
    return flags, uniform_lw, lw_off


@nb.njit(cache=True, fastmath=_FM, error_model="numpy")
def _chunks_max(sums, chunks):
    """The largest candidate log-weight over the chunk sums (``-inf`` if there is none)."""
    m_all = -np.inf
    for c in range(chunks):
        if sums[c, COL_MAX] > m_all:
            m_all = sums[c, COL_MAX]
    return m_all


@nb.njit(cache=True, fastmath=_FM, error_model="numpy")
def _cloud_fit(sums, chunks):
    """``log sum w p(z | x)`` of the step's candidate weights, from the chunk sums."""
    m_all = _chunks_max(sums, chunks)
    if not (m_all > -np.inf and m_all < np.inf):
        return m_all
    total = 0.0
    for c in range(chunks):
        if sums[c, COL_MAX] > -np.inf:
            total += math.exp(sums[c, COL_MAX] - m_all) * sums[c, COL_TOTAL]
    return m_all + math.log(total)


@nb.njit(cache=True, fastmath=_FM, error_model="numpy")
def _tempering_needed(sums, chunks, target):
    """Whether the step's candidate weights (finite) have an ESS below ``target``
    (:meth:`estimators.tempering.Tempering.needed`), from the chunk sums."""
    m_all = _chunks_max(sums, chunks)
    if not (m_all > -np.inf and m_all < np.inf):
        return False
    total = 0.0
    total_sq = 0.0
    for c in range(chunks):
        if sums[c, COL_MAX] > -np.inf:
            f = math.exp(sums[c, COL_MAX] - m_all)
            total += f * sums[c, COL_TOTAL]
            total_sq += f * f * sums[c, COL_TOTAL_SQ]
    return total * total / total_sq < target


def _episode(mrec, qrec, lrec, ext, geo, cfg, buf, w, inp, out, k0, k1, uniform_lw, lw_off):
    """Steps ``k0 .. k1-1`` (see the module docstring): per step the motion kernel's
    ``prepare``, pass 1 (:func:`predict_weigh`, the only part specialised for the models) and
    :func:`_finish`.

    Returns ``(next step, P, Q, lw, cand, uniform_lw, lw_off)`` (the buffers swap roles).
    The normalised log-weights are ``max(lw - lw_off, log(tiny))`` (``-log N`` if
    ``uniform_lw``). On a degenerate step (every candidate log-weight -inf/NaN) the update is
    dropped: the weights stay as they were and the step is flagged recovered; with
    ``cfg.stop_on_degenerate`` the kernel returns after that step so the caller can run a
    recovery hook before resuming. It also returns after a step flagged ``FLAG_INJECT``, and
    before the update of a step where resetting's test fires (``FLAG_RESET``) or that needs
    tempering (``FLAG_TEMPER``): the returned step is that one, its particles moved, its
    weights the prior ones.
    """
    P = buf.P
    Q = buf.Q
    lw = buf.lw
    cand = buf.cand
    k = k0
    pending = False  # w.anc holds survivors not yet gathered (the next pass 1 does it)
    while k < k1:
        rows = inp.row_data[inp.row_start[k] : inp.row_start[k + 1]]
        ctrl = inp.ctrl_data[inp.ctrl_start[k] : inp.ctrl_start[k + 1]]
        motion_prepare(mrec, ctrl, inp.dts[k], w.sv)
        prop = cfg.proposal and rows.shape[0] > 0 and step_noise(mrec, w.sv, w.q, w.qchol)
        tmpl = prop and cfg.templates
        jitter = pending and w.rooted[0] != 0
        if pending:
            P, Q = Q, P  # the moved survivors go to the spare buffer, read from the old one
        S = Q if pending else P
        PREDICT_WEIGH(
            mrec, qrec, lrec, geo, w.sv, rows, P, S, w.anc, pending, lw, uniform_lw, lw_off,
            cand, w.lc, buf.ref, buf.streams, w.sums, w.argmax, cfg.uniforms, cfg.normals,
            jitter, cfg.reg_dims, w.root, cfg.gather_rows, prop, w.q,
            w.qchol, cfg.fd_step, w.corr, w.tmpl, tmpl,
        )  # fmt: skip
        w.rooted[0] = 0
        if cfg.reset and rows.shape[0] > 0:
            n = P.shape[1]
            chunks = (n + CHUNK - 1) // CHUNK
            base = w.tmpl if tmpl else P
            fit = _cloud_fit(w.sums, chunks)
            gap = reset_probe(
                lrec, qrec, geo, cfg, rows, base, lw, uniform_lw, lw_off, fit,
                buf.streams[chunks], w.wsub, w.probe,
            )  # fmt: skip
            if reset_trigger(
                gap, cfg.reset_threshold, cfg.average_drop, cfg.reset_alpha_fast,
                cfg.reset_alpha_slow, w.reset_avg,
            ):  # fmt: skip
                out.flags[k] = FLAG_RESET | (FLAG_PROPOSED if prop else 0)
                return k, P, Q, lw, cand, uniform_lw, lw_off
        if cfg.temper_fraction > 0.0 and rows.shape[0] > 0:
            n = P.shape[1]
            chunks = (n + CHUNK - 1) // CHUNK
            if _tempering_needed(w.sums, chunks, cfg.temper_fraction * n):
                out.flags[k] = FLAG_TEMPER | (FLAG_PROPOSED if prop else 0)
                return k, P, Q, lw, cand, uniform_lw, lw_off
        flags, uniform_lw, lw_off = FINISH(
            geo, cfg, ext, P, lw, cand, buf.streams, buf.ref, buf.avg, w, out, k, rows.shape[0] > 0,
            uniform_lw, lw_off,
        )  # fmt: skip
        if flags & FLAG_UPDATED:
            lw, cand = cand, lw
        pending = (flags & FLAG_RESAMPLED) != 0
        out.flags[k] = flags | (FLAG_PROPOSED if prop else 0)
        k += 1
        if (flags & FLAG_RECOVERED) and cfg.stop_on_degenerate:
            break
        if flags & FLAG_INJECT:
            break
        if flags & FLAG_KLD:  # the caller gathers w.kld_count survivors into new buffers
            return k, P, Q, lw, cand, uniform_lw, lw_off
    if pending:  # the caller sees the resampled particles
        GATHER(P, Q, w.anc, geo, w.rooted[0] != 0, cfg.reg_dims, w.root, buf.streams)
        w.rooted[0] = 0
        P, Q = Q, P
    return k, P, Q, lw, cand, uniform_lw, lw_off


_PASSES = {"serial": (False, "_serial"), "parallel": (True, "_parallel")}


@nb.njit(cache=True)
def _off_jitter(G, lo, m, geo, dims, root, stream):
    """Regularisation's jitter in an engine compiled without the techniques: never called
    (``Settings.reg_h`` is 0 there), it keeps the technique's kernel out of the compile."""


@nb.njit(cache=True)
def _off_regularise(cov, dims, h, root, rooted):
    """See :func:`_off_jitter` (regularisation's bandwidth)."""


@nb.njit(cache=True)
def _off_kld(P, geo, cfg, lc, tab, stream, anc, keys, used):
    """See :func:`_off_jitter` (KLD-sampling, ``Settings.kld`` False)."""
    return 0


def _off_probe(lrec, qrec, geo, cfg, rows, P, lw, uniform_lw, lw_off, fit, stream, wsub, probe):
    """See :func:`_off_jitter` (resetting's probe, ``Settings.reset`` False). An overload,
    compiled into its caller: a cached function of its own would list the model records it
    was compiled for in its cache index, which a process that cannot import a user's record
    module cannot read (see :func:`record_tag`)."""
    raise NotImplementedError("called from compiled code only")


@overload(_off_probe)
def _off_probe_impl(
    lrec, qrec, geo, cfg, rows, P, lw, uniform_lw, lw_off, fit, stream, wsub, probe
):  # fmt: skip
    def impl(lrec, qrec, geo, cfg, rows, P, lw, uniform_lw, lw_off, fit, stream, wsub, probe):
        return 0.0

    return impl


@nb.njit(cache=True)
def _off_trigger(gap, threshold, average_drop, alpha_fast, alpha_slow, avg):
    """See :func:`_off_jitter` (resetting's trigger)."""
    return False


def _off_step_noise(mrec, sv, q, qchol):
    """See :func:`_off_probe` (the linearised proposal, ``Settings.proposal`` False)."""
    raise NotImplementedError("called from compiled code only")


@overload(_off_step_noise)
def _off_step_noise_impl(mrec, sv, q, qchol):
    def impl(mrec, sv, q, qchol):
        return False

    return impl


def _off_propose(mrec, qrec, geo, sv, q, qchol, rows, src, s0, P, lo, m, Z, fd_step, corr):
    """See :func:`_off_probe` (the linearised proposal's draws)."""
    raise NotImplementedError("called from compiled code only")


@overload(_off_propose)
def _off_propose_impl(mrec, qrec, geo, sv, q, qchol, rows, src, s0, P, lo, m, Z, fd_step, corr):
    def impl(mrec, qrec, geo, sv, q, qchol, rows, src, s0, P, lo, m, Z, fd_step, corr):
        return None

    return impl


#: The technique kernels an engine compiled without the robustness techniques binds instead.
#: numba types and compiles every function a kernel calls, whether or not a branch runs, so
#: the plain engine (every run whose PF has none of regularisation, resetting, KLD-sampling,
#: tempering and the proposal) compiles about a quarter faster than the full one.
_TECHNIQUES_OFF = {
    "jitter_chunk": _off_jitter,
    "regularise_resampled": _off_regularise,
    "kld_ancestors": _off_kld,
    "reset_probe": _off_probe,
    "reset_trigger": _off_trigger,
    "step_noise": _off_step_noise,
    "propose": _off_propose,
}
_PASSES_OF: dict[str, dict[str, Any]] = {}
_SHARED: dict[tuple[str, bool], tuple[Any, Any]] = {}
_EPISODES: dict[tuple[str, str, bool], Any] = {}


def launch_threads() -> None:
    """Start numba's threading layer (once per process) before a parallel engine runs.

    The episode itself is not a ``parallel=True`` function: it calls the parallel passes. When
    every one of them comes from numba's on-disk cache, nothing in the process compiles a
    parallel loop or loads a cached function of its own that starts the threading layer, so
    the passes' calls into its scheduler resolve to a null pointer and the process crashes
    (a segmentation fault). Starting the layer first makes those calls resolve."""
    from numba.np.ufunc import parallel

    if not parallel._is_initialized:
        parallel._launch_threads()


def episode(variant: str, tag: str = "", techniques: bool = True) -> Any:
    """The episode dispatcher of ``variant`` (``"serial"`` or ``"parallel"``), compiled on
    first use of each signature.

    ``tag`` separates the specialisations of records defined outside :mod:`models.kernels`
    (a user's kernels; see :func:`record_tag`) into dispatchers of their own: numba keeps one
    cache index per function, and an index that names a user's record type cannot be read by
    a process that cannot import that user's module.

    ``techniques=False`` gives the plain engine, whose technique kernels are no-ops
    (``_TECHNIQUES_OFF``): only for settings with every technique off
    (``reg_h == 0``, ``reset``, ``kld``, ``proposal`` False, ``temper_fraction == 0``).
    """
    key = (variant, tag, techniques)
    if variant == "parallel":
        launch_threads()
    if key not in _EPISODES:
        par, base = _PASSES[variant]
        off = {} if techniques else _TECHNIQUES_OFF
        sfx = base if techniques else base + "_plain"
        if variant not in _PASSES_OF:
            _PASSES_OF[variant] = {
                "REWEIGH": _variant(reweigh, base, par),
                "RESAMPLE": _variant(rs.resample_pass, base, par),
                "TABLES": _variant(rs.multinomial_tables, base, par),
            }
        if (variant, techniques) not in _SHARED:
            _SHARED[(variant, techniques)] = (
                _variant(_finish, sfx, False, **_PASSES_OF[variant], **off),
                _variant(gather, sfx, par, **off),
            )
        finish, gather_ = _SHARED[(variant, techniques)]
        own = sfx + (f"_{tag}" if tag else "")
        _EPISODES[key] = _variant(
            _episode,
            own,
            False,
            PREDICT_WEIGH=_variant(predict_weigh, own, par, **off),
            FINISH=finish,
            GATHER=gather_,
            **off,
        )
    return _EPISODES[key]


def record_tag(*records: Any) -> str:
    """``""`` for records of :mod:`models.kernels`, else a name made of the other records'
    modules (the ``tag`` of :func:`episode`)."""
    mods = sorted({type(r).__module__ for r in records} - {"models.kernels.records"})
    return "_".join("".join(c if c.isalnum() else "_" for c in m) for m in mods)
