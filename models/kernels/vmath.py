"""Branch-free ``exp``, ``sincos`` and ``atan2`` that LLVM can vectorise inside numba loops.

Recommended import: ``from models.kernels import vmath`` (used by the compiled kernels).

numba turns ``math.exp`` and ``math.sin`` into calls to the C library, one element at a time:
a loop that calls them is never vectorised unless numba finds Intel's SVML, which PyPI's
llvmlite cannot use (``numba -s``: "llvmlite Using SVML Patched LLVM: False"). These versions
are plain arithmetic (Cody-Waite range reduction, then the fdlibm/musl minimax polynomials),
with selects instead of branches and a bit cast for ``2**k``, so a loop built from them runs
4 or 8 elements per instruction on AVX2/AVX-512. They never convert a double to an integer
(``np.int64(q)``): AVX2 has no packed conversion, so LLVM would do it one element at a time
inside the vector loop; the integer bits of ``q`` are read from ``q + 1.5 * 2**52`` by a bit
cast instead, the same values (a quarter faster ``vexp``, a sixth faster ``vsincos``).

Accuracy (tested against numpy in ``tests/test_vmath.py``): ``vexp`` within 2 ulp of
``numpy.exp`` on ``[-708, 709]``, exactly 0 below -708.39 (``numpy.exp`` returns subnormals
there, below 1e-307) and for ``-inf``; ``vsincos`` within 2 ulp on ``|x| <= 1e5`` (the
kernels only pass wrapped angles, ``|x| <= pi``); ``vatan2`` within 2 ulp of
``numpy.arctan2`` for finite arguments.

numba's on-disk cache of a kernel does not notice edits to the functions it calls from another
file: after changing this module, run ``python -m estimators.compiled.cache --clear``.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.core.extending import intrinsic


def _bitcast_i64_f64(typingctx, i):
    """Reinterpret the bits of an int64 as a float64 (an LLVM ``bitcast``)."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


def _bitcast_f64_i64(typingctx, x):
    """Reinterpret the bits of a float64 as an int64 (an LLVM ``bitcast``)."""
    sig = types.int64(types.float64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return sig, codegen


_i64_as_f64: Any = intrinsic(_bitcast_i64_f64)
_f64_as_i64: Any = intrinsic(_bitcast_f64_i64)

#: The compiled kernels' fastmath flags (:mod:`models.kernels`, :mod:`estimators.compiled`):
#: no nnan/ninf, since the degenerate-weights branch relies on -inf and NaN.
KERNEL_FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}

#: Fused multiply-add only: no reassociation, which would undo the Cody-Waite splits and the
#: compensated cosine. LLVM keeps these flags per instruction when it inlines the functions
#: into a fastmath caller, so they stay exact there too (numba-level ``inline="always"`` would
#: instead re-type them under the caller's flags).
_FLAGS = {"contract"}

_LOG2E = 1.4426950408889634
# fdlibm's ln2 split: k * _LN2_HI is exact for |k| < 2**11.
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_EXP_MAX = 709.782712893384
_EXP_MIN = -708.3964185322641  # log of the smallest normal double
# 1/j! for the Taylor polynomial of exp on |r| <= ln2/2 (error below 2e-17).
_E2 = 1.0 / 2.0
_E3 = 1.0 / 6.0
_E4 = 1.0 / 24.0
_E5 = 1.0 / 120.0
_E6 = 1.0 / 720.0
_E7 = 1.0 / 5040.0
_E8 = 1.0 / 40320.0
_E9 = 1.0 / 362880.0
_E10 = 1.0 / 3628800.0
_E11 = 1.0 / 39916800.0
_E12 = 1.0 / 479001600.0
_E13 = 1.0 / 6227020800.0
_I52 = np.int64(52)
# 1.5 * 2**52: for an integer-valued double |k| < 2**51, the low bits of ``k + _SHIFTER`` are
# ``k`` in two's complement. The kernels read integers out of doubles through it (a bit cast
# and integer and/shift), since AVX2 has no packed double-to-int64 conversion: LLVM turns
# ``np.int64(k)`` in a vectorised loop into one scalar conversion per element.
_SHIFTER = 6755399441055744.0
_BIAS_SHIFTER = 1023.0 + _SHIFTER


@nb.njit(cache=True, fastmath=_FLAGS, error_model="numpy")
def vexp(x):
    """``exp(x)`` for float64 ``x``: 0 below ``log(tiny)`` and for ``-inf``, ``inf`` above
    ``log(max)``, NaN for NaN."""
    xc = min(max(x, _EXP_MIN), _EXP_MAX)
    k = np.floor(xc * _LOG2E + 0.5)
    r = (xc - k * _LN2_HI) - k * _LN2_LO
    p = _E12 + r * _E13
    p = _E11 + r * p
    p = _E10 + r * p
    p = _E9 + r * p
    p = _E8 + r * p
    p = _E7 + r * p
    p = _E6 + r * p
    p = _E5 + r * p
    p = _E4 + r * p
    p = _E3 + r * p
    p = _E2 + r * p
    p = 1.0 + r * p
    p = 1.0 + r * p
    # 2**k for k in [-1022, 1024]: split in two factors so k = 1024 (x near the top) works,
    # k1 = floor(k / 2) and k - k1, each biased by 1023 and shifted into the exponent field
    # (the low 12 bits of ``k1 + 1023 + _SHIFTER``; see _SHIFTER).
    k1 = np.floor(k * 0.5)
    s1 = _i64_as_f64(_f64_as_i64(k1 + _BIAS_SHIFTER) << _I52)
    s2 = _i64_as_f64(_f64_as_i64((k - k1) + _BIAS_SHIFTER) << _I52)
    y = p * s1 * s2
    y = 0.0 if x < _EXP_MIN else y
    y = np.inf if x > _EXP_MAX else y
    return x if x != x else y


# Cody-Waite split of pi/2 (fdlibm's pio2_1, pio2_2, pio2_3: 33 + 33 + 53 bits).
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
# fdlibm __kernel_sin / __kernel_cos minimax coefficients on |r| <= pi/4.
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11
_I1 = np.int64(1)
_I2 = np.int64(2)


@nb.njit(cache=True, fastmath=_FLAGS, error_model="numpy")
def vsincos(x):
    """``(sin(x), cos(x))`` for float64 ``x`` with ``|x| <= 1e5`` (NaN for NaN and inf)."""
    q = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - q * _PIO2_1) - q * _PIO2_2) - q * _PIO2_3
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (
        ((1.0 - w) - hz) + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    )
    qi = _f64_as_i64(q + _SHIFTER)  # q's low bits (see _SHIFTER)
    odd = (qi & _I1) != 0
    sv = c if odd else s
    cv = s if odd else c
    sv = -sv if (qi & _I2) != 0 else sv
    cv = -cv if ((qi + _I1) & _I2) != 0 else cv
    return sv, cv


# fdlibm's atan: atan(0.5), atan(1) split into high and low parts, and the minimax
# coefficients of atan(x) = x - x (s1 + s2) on |x| < 7/16.
_ATAN_HALF_HI = 4.63647609000806093515e-01
_ATAN_HALF_LO = 2.26987774529616870924e-17
_ATAN_ONE_HI = 7.85398163397448278999e-01
_ATAN_ONE_LO = 3.06161699786838301793e-17
_PIO2_HI = 1.57079632679489655800e00
_PIO2_LO = 6.12323399573676603587e-17
_PI_HI = 3.14159265358979311600e00
_PI_LO = 1.22464679914735317720e-16
_AT0 = 3.33333333333329318027e-01
_AT1 = -1.99999999998764832476e-01
_AT2 = 1.42857142725034663711e-01
_AT3 = -1.11111104054623557880e-01
_AT4 = 9.09088713343650656196e-02
_AT5 = -7.69187620504482999495e-02
_AT6 = 6.66107313738753120669e-02
_AT7 = -5.83357013379057348645e-02
_AT8 = 4.97687799461593236017e-02
_AT9 = -3.65315727442169155270e-02
_AT10 = 1.62858201153657823623e-02


@nb.njit(cache=True, fastmath=_FLAGS, error_model="numpy")
def vatan2(y, x):
    """``atan2(y, x)`` for finite float64 ``y``, ``x`` (0 for ``(0, 0)``): fdlibm's ``atan``
    on ``t = min(|x|, |y|) / max(|x|, |y|)`` in ``[0, 1]`` (reduced about 1/2 and 1), then the
    octant, with selects instead of branches."""
    ax = abs(x)
    ay = abs(y)
    swap = ay > ax
    num = ax if swap else ay
    den = ay if swap else ax
    t = num / den if den > 0.0 else 0.0
    id0 = t >= 0.4375
    id1 = t >= 0.6875
    xr = (t - 1.0) / (t + 1.0) if id1 else ((2.0 * t - 1.0) / (2.0 + t) if id0 else t)
    hi = _ATAN_ONE_HI if id1 else _ATAN_HALF_HI
    lo = _ATAN_ONE_LO if id1 else _ATAN_HALF_LO
    z = xr * xr
    w = z * z
    s1 = z * (_AT0 + w * (_AT2 + w * (_AT4 + w * (_AT6 + w * (_AT8 + w * _AT10)))))
    s2 = w * (_AT1 + w * (_AT3 + w * (_AT5 + w * (_AT7 + w * _AT9))))
    a = (hi - ((xr * (s1 + s2) - lo) - xr)) if id0 else (xr - xr * (s1 + s2))
    a = (_PIO2_HI - a) + _PIO2_LO if swap else a
    a = (_PI_HI - a) + _PI_LO if x < 0.0 else a
    return math.copysign(a, y)
