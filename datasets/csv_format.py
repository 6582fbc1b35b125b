"""The project's CSV format for the seed scenario's logs, with a strict validating loader.

Recommended import: ``from datasets import csv_format``.

Columns (header row required, order free):

=========== ======== =============================================================
column      unit     meaning
=========== ======== =============================================================
t           s        time stamp, strictly increasing
yaw         rad      compass yaw, global convention (CCW from east)
lidar_x     m        pylon in the lidar frame, x right (empty/NaN: not seen)
lidar_y     m        pylon in the lidar frame, y forward (empty/NaN: not seen)
gps_x       m        GPS east, global frame (empty/NaN: no fix)
gps_y       m        GPS north, global frame
accel_x     m/s^2    IMU acceleration, x forward
accel_y     m/s^2    IMU acceleration, y left
true_x      m        optional ground truth (all three or none)
true_y      m
true_yaw    rad
=========== ======== =============================================================

A sidecar ``run.yaml`` beside ``run.csv`` may hold ``landmarks: [[x, y], ...]``,
``expected_path: [[x, y], ...]`` and ``start_pose: [x, y, yaw]``; without it the seed's values
hold (pylon at (5, -5), the clockwise 10 m square from the origin, start at the origin).

Every problem raises :class:`~datasets.types.DatasetError` with one line naming the file, the
line and the column.
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from datasets.atomic import atomic_write_text
from datasets.types import (
    SEED_EXPECTED_PATH,
    SEED_LANDMARKS,
    SEED_START_POSE,
    DatasetError,
    Episode,
    FloatArray,
    Scenario,
)

REQUIRED_COLUMNS = ("t", "yaw", "lidar_x", "lidar_y", "gps_x", "gps_y", "accel_x", "accel_y")
TRUTH_COLUMNS = ("true_x", "true_y", "true_yaw")
#: Columns where an empty cell or NaN means "the sensor missed"; everywhere else it is an error.
NULLABLE_COLUMNS = frozenset({"lidar_x", "lidar_y", "gps_x", "gps_y"})
#: Largest magnitude accepted in any cell (a 10 m lab field; anything beyond is a unit error).
MAX_ABS_VALUE = 1e6
SIDECAR_KEYS = frozenset({"landmarks", "expected_path", "start_pose"})
MAX_FILE_BYTES = 2 * 1024**3


def _fail(path: Path, msg: str) -> DatasetError:
    return DatasetError(f"{path}: {msg}")


def read_text(path: Path) -> str:
    """Read a text file, turning every OS or encoding problem into one DatasetError."""
    if not path.exists():
        raise _fail(path, "no such file")
    if path.is_dir():
        raise _fail(path, "is a directory, not a CSV file")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise _fail(path, f"cannot read ({exc.strerror})") from None
    if (
        raw[:2] == b"\x1f\x8b"
        or raw[:4] == b"PK\x03\x04"
        or raw[:3] == b"BZh"
        or raw[:6] == b"\xfd7zXZ\x00"
    ):
        raise _fail(path, "is a compressed archive, not a CSV file (decompress it first)")
    if b"\x00" in raw[:4096]:
        raise _fail(path, "is a binary file, not a CSV file")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise _fail(path, f"is not UTF-8 text (byte {exc.start})") from None


def _parse_cell(path: Path, line: int, column: str, cell: str) -> float:
    text = cell.strip()
    if text == "" or text.lower() in {"nan", "na", "null"}:
        if column in NULLABLE_COLUMNS:
            return math.nan
        raise _fail(path, f"line {line}, column '{column}': empty or NaN value is not allowed here")
    try:
        value = float(text)
    except ValueError:
        raise _fail(path, f"line {line}, column '{column}': not a number: {text[:40]!r}") from None
    if not math.isfinite(value):
        if math.isnan(value) and column in NULLABLE_COLUMNS:
            return math.nan
        raise _fail(path, f"line {line}, column '{column}': {text!r} is not a finite number")
    if abs(value) > MAX_ABS_VALUE:
        raise _fail(path, f"line {line}, column '{column}': absurd magnitude {value:g}")
    return value


def read_table(path: str | os.PathLike[str]) -> dict[str, FloatArray]:
    """Parse and validate the CSV columns; returns ``{column: (T,) float array}``."""
    p = Path(path)
    text = read_text(p)
    rows = list(csv.reader(io.StringIO(text)))
    while rows and not any(c.strip() for c in rows[-1]):
        rows.pop()
    if not rows:
        raise _fail(p, "empty file (expected a header row and data rows)")
    header = [h.strip() for h in rows[0]]
    seen: set[str] = set()
    for name in header:
        if name in seen:
            raise _fail(p, f"line 1: duplicated column '{name}'")
        seen.add(name)
    missing = [c for c in REQUIRED_COLUMNS if c not in seen]
    if missing:
        raise _fail(
            p, f"line 1: missing column(s) {', '.join(missing)} (header: {','.join(header)})"
        )
    truth_present = [c for c in TRUTH_COLUMNS if c in seen]
    if truth_present and len(truth_present) != len(TRUTH_COLUMNS):
        absent = [c for c in TRUTH_COLUMNS if c not in seen]
        raise _fail(
            p, f"line 1: ground truth needs all of true_x, true_y, true_yaw; missing {absent}"
        )
    if len(rows) == 1:
        raise _fail(p, "header only, no data rows")
    wanted = [*REQUIRED_COLUMNS, *truth_present]
    index = {name: header.index(name) for name in wanted}
    data = {name: np.empty(len(rows) - 1) for name in wanted}
    for k, row in enumerate(rows[1:]):
        line = k + 2
        if len(row) != len(header):
            raise _fail(p, f"line {line}: {len(row)} fields, header has {len(header)}")
        for name in wanted:
            data[name][k] = _parse_cell(p, line, name, row[index[name]])
    t = data["t"]
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        word = "duplicated" if steps[bad[0]] == 0 else "decreasing"
        raise _fail(
            p, f"line {k + 2}, column 't': {word} time stamp {t[k]:g} (previous {t[k - 1]:g})"
        )
    lidar_nan = np.isnan(data["lidar_x"]) != np.isnan(data["lidar_y"])
    if np.any(lidar_nan):
        k = int(np.flatnonzero(lidar_nan)[0])
        raise _fail(
            p, f"line {k + 2}, column 'lidar_x': lidar_x and lidar_y must be both set or both empty"
        )
    return data


def _points(p: Path, key: str, value: Any, width: int, min_count: int) -> FloatArray:
    err = _fail(
        p,
        f"sidecar key '{key}' must be a list of [{', '.join(['x', 'y', 'yaw'][:width])}] "
        f"with at least {min_count} entr{'y' if min_count == 1 else 'ies'}",
    )
    if not isinstance(value, list) or len(value) < min_count:
        raise err
    out = []
    for item in value:
        if not isinstance(item, list) or len(item) != width:
            raise err
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in item):
            raise err
        out.append([float(v) for v in item])
    arr = np.array(out, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise _fail(p, f"sidecar key '{key}' holds a non-finite number")
    return arr


def read_sidecar(csv_path: str | os.PathLike[str]) -> Scenario:
    """The scenario from ``<stem>.yaml`` beside the CSV, or the seed's when there is none."""
    p = Path(csv_path).with_suffix(".yaml")
    landmarks = np.array(SEED_LANDMARKS)
    path = np.array(SEED_EXPECTED_PATH)
    start = np.array(SEED_START_POSE)
    if p.exists():
        try:
            doc = yaml.safe_load(read_text(p))
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f"line {mark.line + 1}: " if mark is not None else ""
            raise _fail(p, f"{where}not valid YAML") from None
        if doc is None:
            doc = {}
        if not isinstance(doc, dict):
            raise _fail(
                p, "sidecar must be a mapping with keys landmarks, expected_path, start_pose"
            )
        unknown = sorted(set(map(str, doc)) - SIDECAR_KEYS)
        if unknown:
            raise _fail(p, f"unknown sidecar key(s) {unknown}; valid: {sorted(SIDECAR_KEYS)}")
        if "landmarks" in doc:
            landmarks = _points(p, "landmarks", doc["landmarks"], 2, 1)
        if "expected_path" in doc:
            path = _points(p, "expected_path", doc["expected_path"], 2, 2)
        if "start_pose" in doc:
            start = _points(p, "start_pose", [doc["start_pose"]], 3, 1)[0]
    return Scenario(landmarks=landmarks, expected_path=path, start_pose=start)


def episode_from_table(
    data: dict[str, FloatArray], scenario: Scenario, *, name: str, source: str
) -> Episode:
    """Build an :class:`Episode` from validated columns (the seed scenario's sensor suite)."""
    t = data["t"]
    dt = np.concatenate([[0.0], np.diff(t)])
    nominal = float(np.median(dt[1:])) if len(t) > 1 else 0.1
    controls = np.column_stack([data["yaw"], data["accel_x"], data["accel_y"]])
    lidar = np.column_stack([data["lidar_x"], data["lidar_y"]])
    seen = np.isfinite(lidar[:, 0])
    empty = np.empty((0, 2))
    measurements = [lidar[k : k + 1] if seen[k] else empty for k in range(len(t))]
    truth = None
    if "true_x" in data:
        truth = np.column_stack([data["true_x"], data["true_y"], data["true_yaw"]])
    return Episode(
        name=name,
        source=source,
        t=t,
        dt=dt,
        controls=controls,
        measurements=measurements,
        scenario=scenario,
        truth=truth,
        gps=np.column_stack([data["gps_x"], data["gps_y"]]),
        nominal_dt=nominal,
        first_yaw=float(data["yaw"][0]),
        kind="pylon",
        extras={"lidar": lidar},
    )


def load_csv(path: str | os.PathLike[str]) -> Episode:
    """Load and validate a CSV log (and its sidecar) into an :class:`Episode`."""
    p = Path(path)
    data = read_table(p)
    scenario = read_sidecar(p)
    return episode_from_table(data, scenario, name=p.stem, source=str(p))


def write_csv(
    path: str | os.PathLike[str], data: dict[str, FloatArray], scenario: Scenario
) -> None:
    """Write columns (and the sidecar YAML) in the project's format, atomically."""
    p = Path(path)
    columns = [c for c in (*REQUIRED_COLUMNS, *TRUTH_COLUMNS) if c in data]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for k in range(len(data["t"])):
        writer.writerow(
            ["" if math.isnan(v) else f"{v:.6f}" for v in (data[c][k] for c in columns)]
        )
    sidecar = {
        "landmarks": scenario.landmarks.tolist(),
        "start_pose": scenario.start_pose.tolist(),
    }
    if scenario.expected_path is not None:
        sidecar["expected_path"] = scenario.expected_path.tolist()
    atomic_write_text(p.with_suffix(".yaml"), yaml.safe_dump(sidecar, default_flow_style=None))
    atomic_write_text(p, buf.getvalue())
