"""Kernels of the robust likelihoods (:mod:`models.robust`): the outlier mixture and the
Student-t, applied to one row's per-particle values.

Recommended import: ``from models.kernels import robust`` (numba; imported by the engine).
"""

from __future__ import annotations

import math

from models.kernels.common import kernel


@kernel
def mix_chunk(log_keep, log_out, ll, m):
    """``ll[j] = log((1 - eps) exp(ll[j]) + eps u)`` with ``log_keep = log(1 - eps)`` and
    ``log_out = log(eps u)`` (:func:`models.robust.mix_outliers`; NaN counts as ``-inf``)."""
    for j in range(m):
        a = ll[j]
        if not (a > -math.inf):  # -inf or NaN: only the outlier term is left
            ll[j] = log_out
            continue
        a = a + log_keep
        hi = a if a > log_out else log_out
        lo = log_out if a > log_out else a
        ll[j] = hi + math.log1p(math.exp(lo - hi))


@kernel
def student_chunk(const, half_nu_m, inv_nu, d2, m):
    """``d2[j] = const - (nu + m) / 2 log1p(d2[j] / nu)`` (the Student-t log-density)."""
    for j in range(m):
        d2[j] = const - half_nu_m * math.log1p(d2[j] * inv_nu)
