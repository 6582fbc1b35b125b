"""What every kernel module shares: the jit decorator, angle wrapping, constants.

Recommended import: ``from models.kernels.common import kernel, wrap_floor``.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

from models.kernels.vmath import KERNEL_FASTMATH

PI = math.pi
TWO_PI = 2.0 * math.pi
INV_TWO_PI = 1.0 / TWO_PI
NEG_INF = -np.inf


def kernel(fn: Any) -> Any:
    """``numba.njit`` with the kernels' flags: cached on disk, fastmath without nnan/ninf (the
    engine relies on -inf and NaN), numpy's error model (no ZeroDivisionError checks)."""
    return nb.njit(cache=True, fastmath=KERNEL_FASTMATH, error_model="numpy")(fn)


@nb.njit(inline="always", fastmath=KERNEL_FASTMATH, error_model="numpy")
def wrap_floor(a):
    """``a`` wrapped to ``[-pi, pi)`` through ``floor`` (:func:`models.angles.wrap_fast`)."""
    return a - TWO_PI * np.floor((a + PI) * INV_TWO_PI)
