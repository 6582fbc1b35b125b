"""The HMC ENGR205 lab logs (``../shared/data/hmc_e205_pylon_square/*_filtered.csv``), as they are.

Recommended import: ``from datasets import e205``; ``e205.load_e205(path)``.

The raw format (see that folder's README): CSV with **no header**, every row ending in a
trailing comma (13 fields, the last empty); columns ``X, Y, Z`` (the pylon in the lidar frame:
x right, y forward, z up; m), a packed 64-bit time stamp written as a float, GPS latitude and
longitude (deg), compass yaw (deg, **clockwise**, 0 = east at the start), pitch, roll (deg),
IMU accelerations x (forward), y (left), z.

What the loader makes of it (the same :class:`~datasets.types.Episode` as
:func:`datasets.csv_format.episode_from_table`, so every seed-scenario model runs on it):

* time: ``t = (int(ts) & 0xFFFFFFFF) * 1e-6`` s (the monotonic microsecond counter, unwrapped
  if it rolls over), relative to the first row; ``dt`` is the real, irregular step
  (``time_base="stamps"``, the default). ``time_base="fixed"`` ignores the stamps and uses
  ``t = k * fixed_dt`` (what the labs did: dt = 0.1 s);
* controls ``[compass_yaw, accel_x, accel_y]`` with ``compass_yaw = compass_deg_to_yaw(Yaw)``;
* one lidar row ``(1, 2)`` per step (the pylon in the lidar frame);
* GPS projected equirectangularly about the first fix with ``R = 6.3781e6`` m (the labs'
  value): ``x = R (lon - lon0) cos(lat0)``, ``y = R (lat - lat0)`` (radians);
* ``gps_lag`` (s, default 0: as logged) shifts the GPS earlier by that much. In both lab logs
  the GPS trails the lidar: the RMS distance between the raw lidar inversion and the GPS is
  3.6 m as logged and 1.03 m / 0.97 m when the GPS is read 7.25 s / 6.75 s later (runs 16_59_7
  and 17_21_59, over the span both cover; the data README's "about 1 m off" holds only after
  that shift);
* no ground truth; the scenario is the seed's (pylon at (5, -5), the clockwise 10 m square
  from the origin, start at the origin facing east); ``nominal_dt`` (0.1 s, the log's rate) is
  the dt of eq. (2), so the seed motion model's ``V = 40 m / (rows x 0.1 s)`` as in the labs.

Anything else (a header, a wrong number of fields, a non-number, a time stamp that goes back)
raises one :class:`~datasets.types.DatasetError` line naming the file and the line.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np

from datasets.csv_format import episode_from_table, read_text
from datasets.types import DatasetError, Episode, FloatArray, Scenario
from models.frames import compass_deg_to_yaw

#: Earth radius used by the labs' equirectangular GPS projection (m).
EARTH_RADIUS = 6.3781e6
#: Fields per row: 12 values and the empty field after the trailing comma.
N_FIELDS = 13
COLUMNS = (
    "X",
    "Y",
    "Z",
    "Time Stamp",
    "Latitude",
    "Longitude",
    "Yaw",
    "Pitch",
    "Roll",
    "AccelX",
    "AccelY",
    "AccelZ",
)
TIME_BASES = ("stamps", "fixed")


def _fail(path: Path, msg: str) -> DatasetError:
    return DatasetError(f"{path}: {msg} (expected the raw E205 lab log: see datasets/e205.py)")


def read_raw(path: str | os.PathLike[str]) -> FloatArray:
    """Parse and validate the raw rows: a ``(T, 12)`` float array in :data:`COLUMNS` order."""
    p = Path(path)
    text = read_text(p)
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise _fail(p, "empty file")
    out = np.empty((len(lines), len(COLUMNS)))
    for k, line in enumerate(lines):
        fields = line.split(",")
        if len(fields) != N_FIELDS or fields[-1].strip():
            raise _fail(
                p,
                f"line {k + 1}: {len(fields)} fields; a raw row has 12 values and a trailing comma",
            )
        for j, cell in enumerate(fields[:-1]):
            try:
                value = float(cell)
            except ValueError:
                what = "a header row?" if k == 0 else "not a number"
                raise _fail(
                    p, f"line {k + 1}, column {j + 1} ({COLUMNS[j]}): {cell[:30]!r} is {what}"
                ) from None
            if not math.isfinite(value):
                raise _fail(p, f"line {k + 1}, column {j + 1} ({COLUMNS[j]}): not finite")
            out[k, j] = value
    return out


def stamp_seconds(stamps: FloatArray) -> FloatArray:
    """Relative time (s) from the packed stamps: the low 32 bits are microseconds (unwrapped)."""
    micros = np.array([int(s) & 0xFFFFFFFF for s in stamps], dtype=np.float64)
    steps = np.diff(micros)
    steps[steps < -(2.0**31)] += 2.0**32  # the 32-bit counter rolled over
    return np.concatenate([[0.0], np.cumsum(steps)]) * 1e-6


def gps_to_local(lat_deg: FloatArray, lon_deg: FloatArray) -> FloatArray:
    """Equirectangular projection about the first fix: ``(T, 2)`` metres east, north."""
    lat = np.deg2rad(lat_deg)
    lon = np.deg2rad(lon_deg)
    x = EARTH_RADIUS * (lon - lon[0]) * np.cos(lat[0])
    y = EARTH_RADIUS * (lat - lat[0])
    return np.column_stack([x, y])


def load_e205(
    path: str | os.PathLike[str],
    *,
    time_base: str = "stamps",
    fixed_dt: float = 0.1,
    nominal_dt: float = 0.1,
    gps_lag: float = 0.0,
) -> Episode:
    """Load one raw E205 log into a seed-scenario :class:`Episode` (see the module docstring)."""
    p = Path(path)
    if time_base not in TIME_BASES:
        raise DatasetError(f"dataset.time_base must be one of {TIME_BASES}, got {time_base!r}")
    if isinstance(gps_lag, bool) or not (isinstance(gps_lag, int | float) and gps_lag >= 0):
        raise DatasetError(f"dataset.gps_lag must be a number >= 0 s, got {gps_lag!r}")
    for key, value in (("fixed_dt", fixed_dt), ("nominal_dt", nominal_dt)):
        if isinstance(value, bool) or not (isinstance(value, int | float) and value > 0):
            raise DatasetError(f"dataset.{key} must be a number > 0 s, got {value!r}")
    raw = read_raw(p)
    if time_base == "stamps":
        t = stamp_seconds(raw[:, 3])
        back = np.flatnonzero(np.diff(t) <= 0)
        if back.size:
            k = int(back[0]) + 1
            raise _fail(p, f"line {k + 1}: time stamp does not increase ({t[k]:.6f} s)")
    else:
        t = np.arange(len(raw), dtype=np.float64) * float(fixed_dt)
    gps = gps_to_local(raw[:, 4], raw[:, 5])
    if gps_lag > 0:
        # The fix logged at t was taken at t - gps_lag: read it gps_lag later (the last fix is
        # held at the end of the run).
        gps = np.column_stack([np.interp(t + gps_lag, t, gps[:, i]) for i in range(2)])
    data = {
        "t": t,
        "yaw": compass_deg_to_yaw(raw[:, 6]),
        "lidar_x": raw[:, 0],
        "lidar_y": raw[:, 1],
        "gps_x": gps[:, 0],
        "gps_y": gps[:, 1],
        "accel_x": raw[:, 9],
        "accel_y": raw[:, 10],
    }
    ep = episode_from_table(data, Scenario.seed(), name=p.stem, source=str(p))
    # The log's nominal rate is 10 Hz (eq. 2's dt); the stamps' median step reads 0.0993 s only
    # because the float64 packing rounds the microsecond counter to 1.024 ms.
    return dataclasses.replace(ep, nominal_dt=float(nominal_dt))
