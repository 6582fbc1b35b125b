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
#: Columns that come in pairs: both set or both empty on a row.
PAIRED_COLUMNS = (("lidar_x", "lidar_y"), ("gps_x", "gps_y"))
#: Largest magnitude accepted in any cell (a 10 m lab field; anything beyond is a unit error).
MAX_ABS_VALUE = 1e6
#: Tighter per-column bounds on the magnitude (anything beyond is a unit or export error):
#: ``t`` may be Unix seconds; angles are radians within one turn (degrees are rejected); a lidar
#: return beyond 1 km or an acceleration beyond 100 g is not a measurement.
COLUMN_LIMITS: dict[str, tuple[float, str]] = {
    "t": (1e10, "s"),
    "yaw": (2 * math.pi + 1e-6, "rad (degrees? angles must be radians within one turn)"),
    "true_yaw": (2 * math.pi + 1e-6, "rad (degrees? angles must be radians within one turn)"),
    "lidar_x": (1e3, "m"),
    "lidar_y": (1e3, "m"),
    "accel_x": (1e3, "m/s^2"),
    "accel_y": (1e3, "m/s^2"),
}
#: Default tolerance on irregular steps: a gap longer than this many nominal steps (the median
#: step) is an error unless ``max_gap`` (s) says otherwise. The real pylon logs have gaps of
#: 0.2-0.6 s at a nominal 0.1 s (2-6x); a 10x gap means a log was cut or concatenated.
MAX_GAP_FACTOR = 10.0
#: A median step longer than this (s) means ``t`` is not in seconds (milliseconds, say).
MAX_NOMINAL_DT = 10.0
SIDECAR_KEYS = frozenset({"landmarks", "expected_path", "start_pose"})
MAX_FILE_BYTES = 2 * 1024**3
#: Leading bytes of compressed or archive formats (gzip, zip, bzip2, xz, zstd, 7z, rar) and PDF.
_MAGIC = (
    (b"\x1f\x8b", "a compressed archive"),
    (b"PK\x03\x04", "a compressed archive"),
    (b"BZh", "a compressed archive"),
    (b"\xfd7zXZ\x00", "a compressed archive"),
    (b"\x28\xb5\x2f\xfd", "a compressed archive"),
    (b"7z\xbc\xaf\x27\x1c", "a compressed archive"),
    (b"Rar!", "a compressed archive"),
    (b"%PDF", "a PDF document"),
)


def _fail(path: Path, msg: str) -> DatasetError:
    return DatasetError(f"{path}: {msg}")


def read_text(path: Path, kind: str = "CSV") -> str:
    """Read a text file, turning every OS or encoding problem into one DatasetError."""
    if not path.exists():
        raise _fail(path, "no such file")
    if path.is_dir():
        raise _fail(path, f"is a directory, not a {kind} file")
    if not path.is_file():
        raise _fail(path, "is not a regular file")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise _fail(path, f"is {size / 1024**3:.1f} GiB, larger than the 2 GiB limit")
        raw = path.read_bytes()
    except OSError as exc:
        raise _fail(path, f"cannot read ({exc.strerror})") from None
    for magic, what in _MAGIC:
        if raw.startswith(magic):
            suffix = " (decompress it first)" if "compressed" in what else ""
            raise _fail(path, f"is {what}, not a {kind} file{suffix}")
    nul = raw.find(b"\x00")
    if nul >= 0:
        line = raw.count(b"\n", 0, nul) + 1
        raise _fail(path, f"line {line}: is a binary file, not a {kind} file (NUL byte at {nul})")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise _fail(path, f"line {line}: is not UTF-8 text (byte {exc.start})") from None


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
        raise _fail(path, f"line {line}, column '{column}': {text[:40]!r} is not a finite number")
    limit, unit = COLUMN_LIMITS.get(column, (MAX_ABS_VALUE, ""))
    if abs(value) > limit:
        raise _fail(
            path,
            f"line {line}, column '{column}': absurd magnitude {value:g} "
            f"(limit {limit:g}{' ' + unit if unit else ''})",
        )
    return value


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _records(p: Path, text: str) -> list[tuple[int, list[str]]]:
    """``(line number, fields)`` of every CSV record, trailing blank lines dropped."""
    reader = csv.reader(io.StringIO(text))
    out: list[tuple[int, list[str]]] = []
    try:
        for row in reader:
            start = out[-1][0] + 1 if out else 1
            if any("\n" in cell or "\r" in cell for cell in row):
                raise _fail(
                    p, f"line {start}: a quoted field runs over several lines (unclosed quote?)"
                )
            out.append((reader.line_num, row))
    except csv.Error as exc:
        raise _fail(p, f"line {reader.line_num + 1}: not valid CSV ({exc})") from None
    while out and not any(c.strip() for c in out[-1][1]):
        out.pop()
    return out


def read_table(
    path: str | os.PathLike[str], *, max_gap: float | None = None
) -> dict[str, FloatArray]:
    """Parse and validate the CSV columns; returns ``{column: (T,) float array}``.

    ``max_gap`` (s) is the longest accepted step between two time stamps; ``None`` means
    :data:`MAX_GAP_FACTOR` times the nominal (median) step.
    """
    p = Path(path)
    if max_gap is not None and not (isinstance(max_gap, int | float) and max_gap > 0):
        raise _fail(p, f"max_gap must be a number of seconds > 0 or null, got {max_gap!r}")
    text = read_text(p)
    records = _records(p, text)
    if not records:
        raise _fail(p, "empty file (expected a header row and data rows)")
    header_line, raw_header = records[0]
    header = [h.strip() for h in raw_header]
    if header and all(_is_number(h) or not h for h in header):
        raise _fail(
            p,
            f"line {header_line}: no header row (the first line is numbers); missing column(s) "
            f"{', '.join(REQUIRED_COLUMNS)}",
        )
    seen: set[str] = set()
    for name in header:
        if name in seen and name:
            raise _fail(p, f"line {header_line}: duplicated column '{name}'")
        seen.add(name)
    missing = [c for c in REQUIRED_COLUMNS if c not in seen]
    if missing:
        shown = ",".join(header)
        shown = shown if len(shown) <= 120 else shown[:117] + "..."
        raise _fail(
            p, f"line {header_line}: missing column(s) {', '.join(missing)} (header: {shown})"
        )
    truth_present = [c for c in TRUTH_COLUMNS if c in seen]
    if truth_present and len(truth_present) != len(TRUTH_COLUMNS):
        absent = [c for c in TRUTH_COLUMNS if c not in seen]
        raise _fail(
            p,
            f"line {header_line}: ground truth needs all of true_x, true_y, true_yaw; "
            f"missing {absent}",
        )
    if len(records) == 1:
        raise _fail(p, "header only, no data rows")
    wanted = [*REQUIRED_COLUMNS, *truth_present]
    index = {name: header.index(name) for name in wanted}
    n = len(records) - 1
    data = {name: np.empty(n) for name in wanted}
    lines = np.empty(n, dtype=np.int64)
    for k, (line, row) in enumerate(records[1:]):
        lines[k] = line
        if len(row) != len(header):
            what = "blank line" if not row else f"{len(row)} fields"
            raise _fail(p, f"line {line}: {what}, header has {len(header)} fields")
        for name in wanted:
            data[name][k] = _parse_cell(p, line, name, row[index[name]])
    t = data["t"]
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        word = "duplicated" if steps[bad[0]] == 0 else "decreasing"
        raise _fail(
            p,
            f"line {lines[k]}, column 't': {word} time stamp {t[k]:g} (previous {t[k - 1]:g})",
        )
    if steps.size:
        nominal = float(np.median(steps))
        if nominal > MAX_NOMINAL_DT:
            raise _fail(
                p,
                f"column 't': median step {nominal:g} s; time stamps must be in seconds "
                "(milliseconds?)",
            )
        limit = MAX_GAP_FACTOR * nominal if max_gap is None else float(max_gap)
        gaps = np.flatnonzero(steps > limit)
        if gaps.size:
            k = int(gaps[0]) + 1
            how = (
                f"{MAX_GAP_FACTOR:g} x the nominal {nominal:g} s step"
                if max_gap is None
                else "dataset.max_gap"
            )
            raise _fail(
                p,
                f"line {lines[k]}, column 't': gap of {steps[k - 1]:g} s after t={t[k - 1]:g} "
                f"exceeds the {limit:g} s tolerance ({how}; set dataset.max_gap to accept it)",
            )
    for a, b in PAIRED_COLUMNS:
        odd = np.isnan(data[a]) != np.isnan(data[b])
        if np.any(odd):
            k = int(np.flatnonzero(odd)[0])
            raise _fail(
                p, f"line {lines[k]}, column '{a}': {a} and {b} must be both set or both empty"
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
    if np.any(np.abs(arr) > MAX_ABS_VALUE):
        raise _fail(p, f"sidecar key '{key}': absurd magnitude (limit {MAX_ABS_VALUE:g} m)")
    return arr


def read_sidecar(csv_path: str | os.PathLike[str]) -> Scenario:
    """The scenario from ``<stem>.yaml`` beside the CSV, or the seed's when there is none."""
    p = Path(csv_path).with_suffix(".yaml")
    landmarks = np.array(SEED_LANDMARKS)
    path = np.array(SEED_EXPECTED_PATH)
    start = np.array(SEED_START_POSE)
    if p.exists():
        try:
            doc = yaml.safe_load(read_text(p, "YAML"))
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


def load_csv(path: str | os.PathLike[str], *, max_gap: float | None = None) -> Episode:
    """Load and validate a CSV log (and its sidecar) into an :class:`Episode`.

    ``max_gap`` (s): the longest accepted step between time stamps (see :func:`read_table`).
    """
    p = Path(path)
    data = read_table(p, max_gap=max_gap)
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
