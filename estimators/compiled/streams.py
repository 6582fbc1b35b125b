"""Random streams of the compiled engine: xoshiro256+ per chunk, the ziggurat normal.

Recommended import: ``from estimators.compiled import streams``.

Particles are cut into fixed chunks of :data:`CHUNK` particles. Chunk ``c`` owns a
xoshiro256+ state ``streams[c]`` (four uint64 words drawn once from the run's numpy
``Generator`` at reset) and draws every random number its particles need from it, in a fixed
order (:func:`draw_chunk`). The chunk layout does not depend on the number of threads, so the
same seed gives the same numbers with 1, 2 or 64 threads, serial or parallel. Resampling draws
from the extra state ``streams[n_chunks]`` (systematic, residual) or from each output chunk's
own stream (multinomial, stratified).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from models.kernels.common import kernel

#: Particles per chunk (one random stream each). Fixed: results never depend on threads.
CHUNK = 2048

TWO_M53 = 2.0**-53
_U17 = np.uint64(17)
_U45 = np.uint64(45)
_U19 = np.uint64(19)
_U11 = np.uint64(11)
_M7 = np.uint64(127)
_U32 = np.uint64(32)
_I31 = np.int64(2147483648)


def n_chunks(n: int) -> int:
    """Chunks of ``n`` particles."""
    return (n + CHUNK - 1) // CHUNK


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
#: ``ZIG_K`` as integers (its entries are whole numbers below 2**31): the fast path compares
#: the draw's integer magnitude with it directly, the same test without a conversion.
ZIG_KI = ZIG_K.astype(np.int64)
ZIG_R = 3.442619855899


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


@nb.njit(inline="always", cache=True)
def next_uniform(st):
    """One double in ``[0, 1)`` from the stream ``st`` (a ``(4,)`` uint64 view)."""
    s0, s1, s2, s3, r = _xo(st[0], st[1], st[2], st[3])
    st[0], st[1], st[2], st[3] = s0, s1, s2, s3
    return _u01(r)


@nb.njit(inline="always")
def _normal(s0, s1, s2, s3):
    """One standard normal by the ziggurat (layer from the low 7 bits of an output, magnitude
    from its high 32 bits; the rare rejections draw further outputs)."""
    kn, wn, fn = ZIG_KI, ZIG_W, ZIG_F
    s0, s1, s2, s3, r = _xo(s0, s1, s2, s3)
    iz = np.int64(r & _M7)
    hz = np.int64(r >> _U32) - _I31
    if abs(hz) < kn[iz]:
        return s0, s1, s2, s3, hz * wn[iz]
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
            return s0, s1, s2, s3, x
        s0, s1, s2, s3, r = _xo(s0, s1, s2, s3)
        if fn[iz] + _u01(r) * (fn[iz - 1] - fn[iz]) < math.exp(-0.5 * x * x):
            return s0, s1, s2, s3, x
        s0, s1, s2, s3, r = _xo(s0, s1, s2, s3)
        iz = np.int64(r & _M7)
        hz = np.int64(r >> _U32) - _I31
        if abs(hz) < kn[iz]:
            return s0, s1, s2, s3, hz * wn[iz]


@nb.njit(inline="always")
def draw_fixed(st, m, U, Z, nu, nz):
    """:func:`draw_chunk` with ``nu`` and ``nz`` (the rows of ``U`` and ``Z`` it fills) known
    to the caller: passed as compile-time constants (a motion model's counts, by
    :func:`estimators.compiled.dispatch.motion_draws`), they let LLVM unroll the per-particle
    loops, a third less time for the seed model's one uniform and one normal."""
    s0, s1, s2, s3 = st[0], st[1], st[2], st[3]
    for j in range(m):
        for k in range(nu):
            s0, s1, s2, s3, r = _xo(s0, s1, s2, s3)
            U[k, j] = _u01(r)
        for k in range(nz):
            s0, s1, s2, s3, x = _normal(s0, s1, s2, s3)
            Z[k, j] = x
    st[0], st[1], st[2], st[3] = s0, s1, s2, s3


@kernel
def draw_chunk(st, m, U, Z):
    """The draws of one chunk of ``m`` particles in the engine's fixed order: per particle
    ``j``, its uniforms ``U[0, j], U[1, j], ...`` then its normals ``Z[0, j], ...``."""
    draw_fixed(st, m, U, Z, U.shape[0], Z.shape[0])


def draws(streams: np.ndarray, n: int, uniforms: int, normals: int) -> tuple[np.ndarray, ...]:
    """The ``(U, Z)`` arrays, ``(uniforms, n)`` and ``(normals, n)``, that one predict step of
    ``n`` particles draws (advancing ``streams`` as the step does); tests feed them to the
    numpy path."""
    U = np.empty((uniforms, n))
    Z = np.empty((normals, n))
    for c in range(n_chunks(n)):
        lo, hi = c * CHUNK, min(n, (c + 1) * CHUNK)
        u = np.empty((uniforms, hi - lo))
        z = np.empty((normals, hi - lo))
        draw_chunk(streams[c], hi - lo, u, z)
        U[:, lo:hi], Z[:, lo:hi] = u, z
    return U, Z
