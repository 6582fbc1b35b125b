"""Kernels of the range-bearing measurement (:mod:`models.range_bearing`).

Recommended import: ``from models.kernels import range_bearing`` (numba; imported by the
engine).

A row is ``[landmark_index, range, bearing]``; the index is checked once per run on the Python
side (:meth:`models.range_bearing.RangeBearingMeasurement.check_rows`), so the kernel reads
the landmark directly. Mirrors
:meth:`models.range_bearing.RangeBearingMeasurement.log_likelihood`, its own outlier mixture
included (:func:`models.kernels.robust.mix_chunk`).
"""

from __future__ import annotations

import math

from models.kernels.common import kernel, wrap_floor
from models.kernels.robust import mix_chunk
from models.kernels.vmath import vatan2


@kernel
def range_bearing_d2(rec, row, P, lo, m, out):
    """Squared Mahalanobis distance of one row, per particle (bearing residual wrapped)."""
    i = int(row[0])
    lx = rec.landmarks[i, 0]
    ly = rec.landmarks[i, 1]
    r = row[1]
    b = row[2]
    isr = 1.0 / rec.sigma_range
    isb = 1.0 / rec.sigma_bearing
    px = P[rec.ix, lo : lo + m]
    py = P[rec.iy, lo : lo + m]
    pt = P[rec.iyaw, lo : lo + m]
    for j in range(m):
        dx = lx - px[j]
        dy = ly - py[j]
        er = (r - math.sqrt(dx * dx + dy * dy)) * isr
        eb = wrap_floor(b - vatan2(dy, dx) + pt[j]) * isb
        out[j] = er * er + eb * eb


@kernel
def range_bearing_loglik(rec, row, P, lo, m, out):
    """The model's robust log-likelihood of one row, per particle."""
    range_bearing_d2(rec, row, P, lo, m, out)
    norm = rec.log_norm
    for j in range(m):
        out[j] = norm - 0.5 * out[j]
    if rec.log_out > -math.inf:
        mix_chunk(rec.log_keep, rec.log_out, out, m)
