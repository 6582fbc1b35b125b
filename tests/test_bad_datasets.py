"""Bad datasets: every malformed input gets one line naming the file, the line and
the column, exit code 2 at the CLI, no traceback and no metrics.json. Each case runs both
in-process (``load_csv``) and through ``python -m eval``."""

from __future__ import annotations

import bz2
import gzip
import io
import lzma
import zipfile
from pathlib import Path

import numpy as np
import pytest
from clitools import one_error_line, run_many

from datasets.csv_format import load_csv
from datasets.types import DatasetError

HEADER = "t,yaw,lidar_x,lidar_y,gps_x,gps_y,accel_x,accel_y"
GOOD_ROW = "{t},0.1,4.9,5.0,0.2,0.1,0.5,-0.2"


def table(n: int = 5, dt: float = 0.1, header: str = HEADER, row: str = GOOD_ROW) -> str:
    lines = [header] + [row.format(t=round(k * dt, 6)) for k in range(n)]
    return "\n".join(lines) + "\n"


def timed(times: list[float], row: str = GOOD_ROW) -> str:
    """A valid table at the given time stamps."""
    return "\n".join([HEADER] + [row.format(t=repr(float(t))) for t in times]) + "\n"


def gapped(n: int, at: int, gap: float) -> str:
    """``n`` rows at 0.1 s steps, except a step of ``gap`` s before row ``at`` (0-based)."""
    times = [0.1 * k if k < at else 0.1 * (k - 1) + gap for k in range(n)]
    return timed([round(t, 6) for t in times])


def with_row(line_no: int, row: str, n: int = 5) -> str:
    """A valid table whose line ``line_no`` (1 = header) is replaced by ``row``."""
    lines = table(n).splitlines()
    lines[line_no - 1] = row
    return "\n".join(lines) + "\n"


def _zip(data: bytes) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("run.csv", data)
    return buf.getvalue()


# (id, file content (str, bytes, or None for a directory), sidecar YAML or None,
#  substrings the one-line message must contain)
CASES: list[tuple[str, str | bytes | None, str | None, list[str]]] = [
    ("empty", "", None, ["empty file"]),
    ("blank-lines-only", "\n\n  \n", None, ["empty file"]),
    ("header-only", HEADER + "\n", None, ["header only"]),
    (
        "missing-column",
        table(header="t,yaw,lidar_x,gps_x,gps_y,accel_x,accel_y", row="{t},0,1,0,0,0,0"),
        None,
        ["line 1", "missing column(s) lidar_y"],
    ),
    (
        "no-header-row",
        "0,0.1,4.9,5,0.2,0.1,0.5,-0.2\n0.1,0.1,4.9,5,0.2,0.1,0.5,-0.2\n",
        None,
        ["line 1", "missing column(s) t, yaw"],
    ),
    (
        "duplicated-column",
        table(header=HEADER + ",yaw", row=GOOD_ROW + ",0"),
        None,
        ["line 1", "duplicated column 'yaw'"],
    ),
    (
        "non-numeric",
        with_row(3, "0.1,abc,4.9,5.0,0.2,0.1,0.5,-0.2"),
        None,
        ["line 3", "column 'yaw'", "not a number"],
    ),
    (
        "empty-not-nullable",
        with_row(4, "0.2,0.1,4.9,5.0,0.2,0.1,,-0.2"),
        None,
        ["line 4", "column 'accel_x'", "empty or NaN"],
    ),
    (
        "nan-not-nullable",
        with_row(4, "0.2,nan,4.9,5.0,0.2,0.1,0.5,-0.2"),
        None,
        ["line 4", "column 'yaw'", "empty or NaN"],
    ),
    (
        "nan-t",
        with_row(2, "NaN,0.1,4.9,5.0,0.2,0.1,0.5,-0.2"),
        None,
        ["line 2", "column 't'", "empty or NaN"],
    ),
    (
        "inf",
        with_row(3, "0.1,0.1,4.9,5.0,0.2,0.1,inf,-0.2"),
        None,
        ["line 3", "column 'accel_x'", "not a finite number"],
    ),
    (
        "minus-inf-in-nullable",
        with_row(3, "0.1,0.1,-inf,5.0,0.2,0.1,0.5,-0.2"),
        None,
        ["line 3", "column 'lidar_x'", "not a finite number"],
    ),
    (
        "lidar-half-missing",
        with_row(3, "0.1,0.1,4.9,,0.2,0.1,0.5,-0.2"),
        None,
        ["line 3", "column 'lidar_x'", "both set or both empty"],
    ),
    (
        "gps-half-missing",
        with_row(5, "0.3,0.1,4.9,5.0,nan,0.1,0.5,-0.2"),
        None,
        ["line 5", "column 'gps_x'", "both set or both empty"],
    ),
    (
        "duplicated-t",
        with_row(4, "0.1,0.1,4.9,5.0,0.2,0.1,0.5,-0.2"),
        None,
        ["line 4", "column 't'", "duplicated time stamp"],
    ),
    (
        "decreasing-t",
        with_row(5, "0.05,0.1,4.9,5.0,0.2,0.1,0.5,-0.2"),
        None,
        ["line 5", "column 't'", "decreasing time stamp"],
    ),
    (
        "gap-over-10x",
        gapped(8, 4, 4.7),
        None,
        ["line 6", "column 't'", "gap of 4.7 s", "10 x the nominal 0.1 s"],
    ),
    ("milliseconds", table(dt=100.0), None, ["column 't'", "must be in seconds"]),
    (
        "absurd-accel",
        with_row(3, "0.1,0.1,4.9,5.0,0.2,0.1,5e4,-0.2"),
        None,
        ["line 3", "column 'accel_x'", "absurd magnitude 50000"],
    ),
    (
        "absurd-position",
        with_row(3, "0.1,0.1,4.9,5.0,3e7,0.1,0.5,-0.2"),
        None,
        ["line 3", "column 'gps_x'", "absurd magnitude"],
    ),
    (
        "yaw-in-degrees",
        with_row(3, "0.1,270,4.9,5.0,0.2,0.1,0.5,-0.2"),
        None,
        ["line 3", "column 'yaw'", "degrees?"],
    ),
    ("short-row", with_row(3, "0.1,0.1,4.9"), None, ["line 3", "3 fields, header has 8"]),
    ("blank-line-inside", with_row(3, ""), None, ["line 3", "blank line"]),
    (
        "truth-partial",
        table(header=HEADER + ",true_x,true_y", row=GOOD_ROW + ",0,0"),
        None,
        ["line 1", "ground truth needs all of"],
    ),
    ("binary", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", None, ["binary file"]),
    ("nul-late", (table(40) + "\x00junk").encode(), None, ["line 42", "binary file"]),
    ("gzip", gzip.compress(table().encode()), None, ["compressed archive", "decompress"]),
    ("zip", _zip(table().encode()), None, ["compressed archive"]),
    ("bzip2", bz2.compress(table().encode()), None, ["compressed archive"]),
    ("xz", lzma.compress(table().encode()), None, ["compressed archive"]),
    ("pdf", b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n", None, ["PDF document"]),
    (
        "latin-1",
        (HEADER + "\n0,0.1,4.9,5,0.2,0.1,0.5,-0.2 \xe9\n").encode("latin-1"),
        None,
        ["line 2", "not UTF-8 text"],
    ),
    ("directory", None, None, ["is a directory"]),
    (
        "unclosed-quote",
        with_row(3, '0.1,"0.1,4.9,5.0,0.2,0.1,0.5,-0.2'),
        None,
        ["line 3", "unclosed quote"],
    ),
    # The sidecar YAML beside the CSV.
    ("sidecar-list", table(), "- 1\n- 2\n", ["run.yaml", "must be a mapping"]),
    (
        "sidecar-landmark-shape",
        table(),
        "landmarks: [[1, 2, 3]]\n",
        ["run.yaml", "'landmarks' must be a list of [x, y]"],
    ),
    ("sidecar-landmark-type", table(), "landmarks: [[a, 2]]\n", ["run.yaml", "'landmarks'"]),
    ("sidecar-bool", table(), "start_pose: [true, 0, 0]\n", ["run.yaml", "'start_pose'"]),
    ("sidecar-scalar-path", table(), "expected_path: 3\n", ["run.yaml", "'expected_path'"]),
    (
        "sidecar-one-point-path",
        table(),
        "expected_path: [[0, 0]]\n",
        ["run.yaml", "at least 2 entries"],
    ),
    (
        "sidecar-unknown-key",
        table(),
        "landmark: [[1, 2]]\n",
        ["run.yaml", "unknown sidecar key(s) ['landmark']"],
    ),
    ("sidecar-invalid-yaml", table(), "landmarks: [[1, 2]\n", ["run.yaml", "not valid YAML"]),
    ("sidecar-inf", table(), "landmarks: [[.inf, 2]]\n", ["run.yaml", "non-finite"]),
    ("sidecar-absurd", table(), "landmarks: [[1.0e+9, 2]]\n", ["run.yaml", "absurd magnitude"]),
    ("sidecar-binary", table(), "\x00\x01", ["run.yaml", "binary file, not a YAML file"]),
]

VALID: list[tuple[str, str, dict[str, float | None]]] = [
    # Missed lidar detections and GPS fixes are allowed (empty or NaN in both columns).
    ("missed-sensors", with_row(3, "0.1,0.1,,,NaN,nan,0.5,-0.2"), {}),
    # Real logs: gaps of 0.2-0.6 s at a nominal 0.1 s are accepted by default (6x < 10x).
    ("real-log-gaps", gapped(12, 5, 0.6), {}),
    # ... and a longer gap when the user sets dataset.max_gap.
    ("max-gap-override", gapped(8, 4, 4.7), {"max_gap": 5.0}),
    # Unix time stamps in seconds are fine.
    ("unix-seconds", timed([1582765088.0 + 0.1 * k for k in range(6)]), {}),
]


def _materialise(tmp: Path, case_id: str, content: str | bytes | None, sidecar: str | None) -> Path:
    d = tmp / case_id
    d.mkdir()
    path = d / "run.csv"
    if content is None:
        path.mkdir()
    elif isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    if sidecar is not None:
        (d / "run.yaml").write_text(sidecar)
    return path


@pytest.mark.parametrize(
    ("case_id", "content", "sidecar", "expected"), CASES, ids=[c[0] for c in CASES]
)
def test_bad_dataset_one_line_error(
    tmp_path: Path,
    case_id: str,
    content: str | bytes | None,
    sidecar: str | None,
    expected: list[str],
) -> None:
    path = _materialise(tmp_path, case_id, content, sidecar)
    with pytest.raises(DatasetError) as info:
        load_csv(path)
    msg = str(info.value)
    assert "\n" not in msg
    named = path.with_suffix(".yaml") if sidecar is not None else path
    assert msg.startswith(f"{named}: "), msg
    for part in expected:
        assert part in msg, (part, msg)


def test_unreadable_file(tmp_path: Path) -> None:
    import os

    path = _materialise(tmp_path, "unreadable", table(), None)
    path.chmod(0)
    try:
        if os.access(path, os.R_OK):  # running as root: permissions do not apply
            pytest.skip("cannot make a file unreadable as root")
        with pytest.raises(DatasetError, match="cannot read"):
            load_csv(path)
    finally:
        path.chmod(0o644)


@pytest.mark.parametrize(("case_id", "content", "options"), VALID, ids=[v[0] for v in VALID])
def test_messy_but_valid_logs_load(
    tmp_path: Path, case_id: str, content: str, options: dict[str, float | None]
) -> None:
    path = _materialise(tmp_path, case_id, content, None)
    ep = load_csv(path, **options)  # type: ignore[arg-type]
    assert ep.n_steps == len(content.strip().splitlines()) - 1
    assert np.all(np.diff(ep.t) > 0)
    assert all(np.all(np.isfinite(m)) for m in ep.measurements)
    if case_id == "missed-sensors":
        assert len(ep.measurements[1]) == 0 and len(ep.measurements[0]) == 1
        assert ep.gps is not None and np.isnan(ep.gps[1]).all()


def test_gap_tolerance_is_relative_to_the_nominal_step(tmp_path: Path) -> None:
    # 0.9 s after 0.1 s steps is 9x: accepted; 1.1 s is 11x: rejected.
    ok = _materialise(tmp_path, "ok", gapped(12, 5, 0.9), None)
    assert load_csv(ok).dt.max() == pytest.approx(0.9)
    bad = _materialise(tmp_path, "bad", gapped(12, 5, 1.1), None)
    with pytest.raises(DatasetError, match=r"gap of 1\.1 s"):
        load_csv(bad)
    with pytest.raises(DatasetError, match="max_gap must be"):
        load_csv(ok, max_gap=-1.0)


def test_cli_every_bad_dataset_exit_2_one_line_no_result(tmp_path: Path) -> None:
    paths = [_materialise(tmp_path, c[0], c[1], c[2]) for c in CASES]
    arg_lists = [
        [
            "dataset=csv",
            f"dataset.path={p}",
            f"hydra.run.dir={tmp_path / ('out_' + c[0])}",
            "output.plots=false",
        ]
        for p, c in zip(paths, CASES, strict=True)
    ]
    for case, path, proc in zip(CASES, paths, run_many(arg_lists, tmp_path), strict=True):
        assert proc.returncode == 2, (case[0], proc.returncode, proc.stderr)
        line = one_error_line(proc)
        named = path.with_suffix(".yaml") if case[2] is not None else path
        assert line.startswith(f"error: {named}: "), (case[0], line)
        for part in case[3]:
            assert part in line, (case[0], part, line)
        out = tmp_path / ("out_" + case[0])
        assert not (out / "metrics.json").exists() and not (out / "steps.csv").exists()


def test_cli_max_gap_option(tmp_path: Path) -> None:
    path = _materialise(tmp_path, "gap", gapped(30, 4, 4.7), None)
    base = ["dataset=csv", f"dataset.path={path}", "output.plots=false", "particles=20"]
    rejected, accepted, bad = run_many(
        [
            [*base, f"hydra.run.dir={tmp_path / 'a'}"],
            [*base, "dataset.max_gap=5", f"hydra.run.dir={tmp_path / 'b'}"],
            [*base, "dataset.max_gap=-2", f"hydra.run.dir={tmp_path / 'c'}"],
        ],
        tmp_path,
    )
    assert rejected.returncode == 2 and "set dataset.max_gap" in one_error_line(rejected)
    assert accepted.returncode == 0, accepted.stderr
    assert (tmp_path / "b" / "metrics.json").exists()
    assert bad.returncode == 2 and "dataset.max_gap must be" in one_error_line(bad)
