"""Odometry calibration against ground truth: the command stream's delay and distance scale.

Recommended import: ``from datasets.calibration import calibrate_odometry``.

Logged odometry is often the velocity *command* rather than a measurement of the motion. Two
systematic errors then dominate a filter's error budget, and neither is white noise that a
larger ``sigma`` can absorb:

* a **delay**: the robot executes a command some time after it is logged (drive latency and
  acceleration limits);
* a **scale**: the robot covers a fixed fraction of the commanded distance (wheel radius,
  slip, commands that are never reached on short moves).

:func:`calibrate_odometry` estimates both from a stretch of log with ground truth:

* the delay is the shift (on a grid of ``grid`` seconds, within ``+-max_delay``) that
  maximises the correlation between the commanded turn rate (held piecewise constant) and the
  truth's turn rate (a central difference over ``+-window`` seconds); the turn rate is used
  because it is the better-excited signal (a robot turns in both directions, while its forward
  speed is mostly 0 or a few set values);
* the scale is the truth's forward distance (each grid step's displacement projected on the
  heading) over the commanded distance ``sum(v dt)``: a ratio of sums, which a delay does not
  change.

Both are properties of the platform, so they are estimated on some runs and applied to others
(``dataset.odometry_delay`` of :mod:`datasets.mrclam`, ``motion.scale_v`` of
:class:`models.odometry.UnicycleOdometry`); ``scripts/calibrate_mrclam_odometry.py`` prints
them per robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datasets.mrclam import odometry_segments
from datasets.types import DatasetError, FloatArray


@dataclass(frozen=True, kw_only=True)
class OdometryCalibration:
    """What :func:`calibrate_odometry` estimated from one log."""

    delay: float  #: s; the motion follows the commands by this much (negative: it leads)
    turn_correlation: float  #: correlation of the turn rates at that delay (1 = perfect)
    scale_v: float  #: truth's forward distance / commanded distance
    distance: float  #: m, the commanded distance the scale rests on


def calibrate_odometry(
    odom: FloatArray,
    truth: FloatArray,
    *,
    grid: float = 0.02,
    window: float = 0.2,
    max_delay: float = 1.0,
) -> OdometryCalibration:
    """Delay and distance scale of ``odom`` ``(M, 3)`` ``[t, v, w]`` against ``truth`` ``(G, 4)``
    ``[t, x, y, yaw]`` (times in seconds, increasing; see the module docstring)."""
    odom = np.asarray(odom, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    if odom.ndim != 2 or odom.shape[1] != 3 or truth.ndim != 2 or truth.shape[1] != 4:
        raise DatasetError("calibrate_odometry needs odometry (M, 3) and truth (G, 4) arrays")
    if not (grid > 0 and window >= grid and max_delay >= 0):
        raise DatasetError("calibrate_odometry: need grid > 0, window >= grid, max_delay >= 0")
    h = round(window / grid)
    lag_max = round(max_delay / grid)
    t0 = max(odom[0, 0], truth[0, 0]) + max_delay + window
    t1 = min(odom[-1, 0], truth[-1, 0]) - max_delay - window
    if t1 - t0 < 10 * (2 * lag_max + 2 * h + 1) * grid:
        raise DatasetError("calibrate_odometry: odometry and truth overlap too little")
    tg = t0 + grid * np.arange(int((t1 - t0) / grid))
    # Commands held piecewise constant, on a grid extended by the largest shift either side.
    te = tg[0] + grid * np.arange(-lag_max, len(tg) + lag_max)
    cmd = odom[np.clip(np.searchsorted(odom[:, 0], te, side="right") - 1, 0, None)]
    w_cmd = cmd[:, 2]
    yaw = np.interp(tg, truth[:, 0], np.unwrap(truth[:, 3]))
    # Truth turn rate at tg[h:-h] (central difference over +-window).
    w_truth = (yaw[2 * h :] - yaw[: -2 * h]) / (2 * h * grid)
    best_lag, best_corr = 0, -np.inf
    for lag in range(-lag_max, lag_max + 1):
        # The command that acts at time t was logged at t - delay.
        start = lag_max + h - lag
        shifted = w_cmd[start : start + len(w_truth)]
        if np.std(shifted) == 0 or np.std(w_truth) == 0:
            continue
        corr = float(np.corrcoef(shifted, w_truth)[0, 1])
        if corr > best_corr:
            best_lag, best_corr = lag, corr
    if not np.isfinite(best_corr):
        raise DatasetError("calibrate_odometry: the log never turns (no delay to estimate)")
    x = np.interp(tg, truth[:, 0], truth[:, 1])
    y = np.interp(tg, truth[:, 0], truth[:, 2])
    forward = np.diff(x) * np.cos(yaw[:-1]) + np.diff(y) * np.sin(yaw[:-1])
    # Commanded distance over the same span: the held commands cut as a filter step would be.
    seg = odometry_segments(odom[:, 0], odom[:, 1:3], np.array([tg[0], tg[-1]]))[1]
    commanded = float(np.sum(seg[:, 0] * seg[:, 1]))
    if commanded <= 0:
        raise DatasetError("calibrate_odometry: the log never moves forward")
    return OdometryCalibration(
        delay=best_lag * grid,
        turn_correlation=best_corr,
        scale_v=float(np.sum(forward)) / commanded,
        distance=commanded,
    )
