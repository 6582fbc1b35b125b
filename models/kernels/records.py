"""Typed parameter records of the compiled models (pure Python: no numba).

Recommended import: ``from models.kernels import records``.

Each record is a flat ``NamedTuple`` of floats, ints and arrays: numba types it by its class
(``instance_class``), which is how :mod:`models.kernels.table` finds the record's kernel, and
a record type specialises the compiled engine once (cached on disk). Records are flat because
numba's parallel loops cannot take a record nested in another.

Layout the kernels share: the particles are rows ``P[r, i]`` of a ``(d + 2, N)`` array, the
``d`` state dimensions in the state space's order, then ``cos`` and ``sin`` of the pose's yaw
(kept up to date by the motion kernel, reused by the measurement kernels and the next motion
step). Index fields (``ix``, ``iy``, ``iyaw``, ``icos``, ``isin``) name those rows.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np


class SeedMotionRecord(NamedTuple):
    """:class:`models.motion.SeedMotion`: speed ``U(0, vmax)``, yaw = compass + noise."""

    vmax: float  #: 2 V, m/s
    sigma_yaw: float  #: rad


class SpeedStateRecord(NamedTuple):
    """:class:`models.motion.SpeedStateMotion` (state ``[x, y, yaw, v]``)."""

    sigma_speed: float
    sigma_yaw: float
    sigma_pos: float


class ImuAccelRecord(NamedTuple):
    """:class:`models.motion.ImuAccelMotion` (the Lab 3 model, 7-D state)."""

    sd_ax: float  #: sqrt(accel_var[0])
    sd_ay: float  #: sqrt(accel_var[1])
    sd_yaw: float  #: sqrt(yaw_var)
    fixed_dt: float  #: s; <= 0: the log's own dt


class UnicycleRecord(NamedTuple):
    """:class:`models.odometry.UnicycleOdometry`: a step's segments integrated once."""

    sigma_v: float
    sigma_w: float
    alpha_v: float
    alpha_w: float
    alpha_vw: float
    scale_v: float
    scale_w: float


class PylonRecord(NamedTuple):
    """:class:`models.measurement.SeedPylonMeasurement` (``lidar_frame=0``: the reading rotated
    into the global frame) or :class:`models.measurement.LidarFrameMeasurement`
    (``lidar_frame=1``: the reading predicted in the lidar frame); isotropic Gaussian."""

    lm_x: float
    lm_y: float
    sigma: float
    lidar_frame: int
    ix: int
    iy: int
    icos: int
    isin: int
    log_norm: float  #: -log(2 pi sigma^2)


class RangeBearingRecord(NamedTuple):
    """:class:`models.range_bearing.RangeBearingMeasurement`: rows ``[index, range, bearing]``
    with the model's own outlier mixture (``log_out = -inf``: none)."""

    landmarks: np.ndarray  #: (L, 2)
    sigma_range: float
    sigma_bearing: float
    ix: int
    iy: int
    iyaw: int
    log_norm: float  #: -log(2 pi) - log(sigma_range sigma_bearing)
    log_keep: float  #: log(1 - eps)
    log_out: float  #: log(eps) + log u; -inf without outliers


class GaussianLikelihood(NamedTuple):
    """The measurement model's own likelihood (``likelihood=gaussian``)."""

    unused: float = 0.0


class MixtureLikelihood(NamedTuple):
    """:class:`models.robust.RobustMeasurement` ``kind="mixture"``: per row
    ``log((1 - eps) p(z | x) + eps u)``."""

    log_keep: float  #: log(1 - eps)
    log_out: float  #: log(eps) + log u


class StudentTLikelihood(NamedTuple):
    """:class:`models.robust.RobustMeasurement` ``kind="student_t"``: per row
    ``const - (nu + m) / 2 log1p(d2 / nu)``, ``d2`` the model's squared Mahalanobis distance."""

    const: float
    half_nu_m: float  #: (nu + m) / 2
    inv_nu: float  #: 1 / nu


class MeasurementKernel(NamedTuple):
    """What a compilable measurement model hands the engine: its record and its likelihood's
    (Python side; the engine passes the two records to the kernels separately)."""

    model: NamedTuple
    likelihood: NamedTuple = GaussianLikelihood()
    #: Raises on rows the kernel cannot read (called once per run on all rows), or None.
    check_rows: Callable[[np.ndarray], None] | None = None


#: The log-normaliser of an ``m``-dimensional Gaussian with ``log det R``.
def gaussian_log_norm(m: int, log_det: float) -> float:
    return float(-0.5 * (m * np.log(2.0 * np.pi) + log_det))
