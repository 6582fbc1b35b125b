"""Typed, saved results of one run; reports and grading read these, never re-run filters.

Recommended import: ``from eval.results import RunResult, save_run, load_run``.

A run directory holds ``steps.csv`` (one row per step), ``belief.npz`` (estimates, covariances,
particle snapshots, references for plots) and, written **last** and atomically,
``metrics.json``. A directory whose ``metrics.json`` exists and parses with ``"complete": true``
is a finished run; anything else is not (an interrupted run leaves no metrics.json).

A run of a sweep that fails (bad input, an exception, a worker that died) leaves
``failed.json`` instead (:func:`record_failure`): its error, the kind of failure and, where
there is one, the traceback. A later successful run of that directory removes it.
"""

from __future__ import annotations

import io
import json
import math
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


def save_run(result: RunResult, out_dir: str | Path) -> None:
    """Write the run's files atomically, ``metrics.json`` last (it marks the run complete)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / STEPS_FILE, result.steps.to_csv(index=False, float_format="%.6g"))
    buf = io.BytesIO()
    np.savez_compressed(buf, **result.arrays)  # type: ignore[arg-type]
    atomic_write_bytes(out / BELIEF_FILE, buf.getvalue())
    metrics = {**_jsonable(result.metrics), "complete": True}
    atomic_write_text(out / METRICS_FILE, json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    clear_failure(out)


def is_complete(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` holds a finished run (a parseable ``metrics.json`` marked complete)."""
    path = Path(run_dir) / METRICS_FILE
    try:
        return bool(json.loads(path.read_text()).get("complete"))
    except (OSError, ValueError, AttributeError):
        return False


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
