"""Typed, saved results of one run; reports and grading read these, never re-run filters.

Recommended import: ``from eval.results import RunResult, save_run, load_run``.

A run directory holds ``steps.csv`` (one row per step), ``belief.npz`` (estimates, covariances,
particle snapshots, references for plots) and, written **last** and atomically,
``metrics.json`` (with the sizes of the other two). A directory whose ``metrics.json`` parses with
``"complete": true`` and whose files have the recorded sizes is a finished run; anything else is
not (an interrupted run leaves no metrics.json).

A run of a sweep that fails (bad input, an exception, a worker that died) leaves
``failed.json`` instead (:func:`record_failure`): its error, the kind of failure and, where
there is one, the traceback. A later successful run of that directory removes it.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from datasets.atomic import atomic_write_bytes, atomic_write_text

METRICS_FILE = "metrics.json"
STEPS_FILE = "steps.csv"
BELIEF_FILE = "belief.npz"
FAILED_FILE = "failed.json"


@dataclass(frozen=True, kw_only=True)
class RunResult:
    """Everything a run produced: summary metrics, the per-step table and the belief arrays."""

    metrics: dict[str, Any]
    steps: pd.DataFrame
    arrays: dict[str, np.ndarray]


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    return value


def steps_csv(steps: pd.DataFrame) -> str:
    """``steps.to_csv(index=False, float_format="%.6g")``, several times faster for the
    float, integer and boolean columns a run's table has (any other column: pandas)."""
    specs, columns = [], []
    for name in steps.columns:
        a = steps[name].to_numpy()
        if a.dtype.kind == "f":
            specs.append("%.6g")
            columns.append(a.astype(np.float64).tolist())
        elif a.dtype.kind in "iu":
            specs.append("%d")
            columns.append(a.tolist())
        elif a.dtype.kind == "b":
            specs.append("%s")
            columns.append(a.tolist())
        else:
            return steps.to_csv(index=False, float_format="%.6g")
    header = ",".join(str(c) for c in steps.columns) + "\n"
    if len(steps) == 0:
        return header
    fmt = ",".join(specs)
    # %.6g renders NaN as "nan", pandas as an empty field; no other value contains "nan"
    body = "\n".join([fmt % row for row in zip(*columns, strict=True)]).replace("nan", "")
    return header + body + "\n"


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An uncompressed ``.npz`` archive of ``arrays`` (what ``np.savez`` writes).

    Uncompressed on purpose: deflate shrinks a 1000-particle run's belief only from about 0.7
    to 0.4 MB and costs more time than the rest of saving the run together.
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for key, value in arrays.items():
            with zf.open(f"{key}.npy", "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=False)
    return buf.getvalue()


def save_run(result: RunResult, out_dir: str | Path) -> None:
    """Write the run's files atomically, ``metrics.json`` last (it marks the run complete).

    No file is flushed to disk (``fsync``) one by one, which would cost more than a short run:
    every file appears whole or not at all for any reader and if the process is killed, and
    ``metrics.json`` records the sizes of the others, so after a crash of the machine a run
    whose files did not all reach the disk does not look finished (:func:`finished_metrics`)
    and a resumed sweep runs it again.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    steps = steps_csv(result.steps).encode("utf-8")
    atomic_write_bytes(out / STEPS_FILE, steps, fsync=False)
    belief = npz_bytes(result.arrays)
    atomic_write_bytes(out / BELIEF_FILE, belief, fsync=False)
    metrics = {
        **_jsonable(result.metrics),
        "files": {STEPS_FILE: len(steps), BELIEF_FILE: len(belief)},
        "complete": True,
    }
    text = json.dumps(metrics, indent=2, allow_nan=False) + "\n"
    atomic_write_text(out / METRICS_FILE, text, fsync=False)
    clear_failure(out)


def finished_metrics(run_dir: str | Path) -> dict[str, Any] | None:
    """The ``metrics.json`` of a finished run in ``run_dir``, or None: it must parse, be
    marked complete, and the files it lists must have the sizes it records."""
    d = Path(run_dir)
    try:
        data = json.loads((d / METRICS_FILE).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or not data.get("complete"):
        return None
    files = data.get("files")
    if isinstance(files, dict):
        for name, size in files.items():
            try:
                if (d / str(name)).stat().st_size != size:
                    return None
            except OSError:
                return None
    return data


def is_complete(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` holds a finished run (:func:`finished_metrics`)."""
    return finished_metrics(run_dir) is not None


def load_metrics(run_dir: str | Path) -> dict[str, Any]:
    """The ``metrics.json`` of a finished run."""
    data: dict[str, Any] = json.loads((Path(run_dir) / METRICS_FILE).read_text())
    return data


def load_run(run_dir: str | Path) -> RunResult:
    """Load a finished run written by :func:`save_run`."""
    d = Path(run_dir)
    with np.load(d / BELIEF_FILE) as npz:
        arrays = {k: npz[k] for k in npz.files}
    return RunResult(metrics=load_metrics(d), steps=pd.read_csv(d / STEPS_FILE), arrays=arrays)


# -- failed runs ------------------------------------------------------------------------------

#: ``kind`` of a failure: ``bad_input`` (an error the CLI would exit 2 for: config, dataset),
#: ``error`` (any other exception in the run), ``lost`` (the job ended without a result or a
#: failure record: its worker was killed, ran out of memory, or the launcher lost it).
FAILURE_KINDS = ("bad_input", "error", "lost")


def record_failure(
    run_dir: str | Path,
    error: str,
    *,
    kind: str,
    traceback: str | None = None,
    config: dict[str, Any] | None = None,
) -> None:
    """Write ``failed.json`` (atomically) into ``run_dir``: the run did not finish, and why."""
    if kind not in FAILURE_KINDS:
        raise ValueError(f"kind must be one of {FAILURE_KINDS}, got {kind!r}")
    doc: dict[str, Any] = {"complete": False, "kind": kind, "error": error}
    if traceback:
        doc["traceback"] = traceback
    if config is not None:
        doc["config"] = _jsonable(config)
    text = json.dumps(doc, indent=2, allow_nan=False, default=str) + "\n"
    atomic_write_text(Path(run_dir) / FAILED_FILE, text)


def load_failure(run_dir: str | Path) -> dict[str, Any] | None:
    """The failure record of ``run_dir`` (None if there is none or it does not parse)."""
    try:
        doc = json.loads((Path(run_dir) / FAILED_FILE).read_text())
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def clear_failure(run_dir: str | Path) -> None:
    """Remove ``run_dir``'s failure record, if any (the run is being retried or finished)."""
    (Path(run_dir) / FAILED_FILE).unlink(missing_ok=True)
