"""Runs of a sweep inside a job: one run (:func:`run_one`) or a batch of runs (:func:`run_batch`).

Recommended import: ``from eval.batch import run_one, run_batch``.

Every run of a sweep goes through :func:`run_one`: it skips a run already finished with the
same config, and a run that fails (bad input, any exception) leaves ``failed.json`` with its
error in its directory instead of stopping the sweep.

With ``hydra.sweeper.runs_per_job=K`` the sweeper (:mod:`eval.sweeper`) writes the resolved
configs of K runs into ``SWEEP_DIR/.batches/NNNNNN.json`` (:func:`write_batches`; runs on the
same dataset go together) and launches one job per file. That job (:func:`run_batch`) runs
them one after the other in its one process: one interpreter start, no config composition
(the sweeper composed them), each dataset loaded once, each run still writing its own
directory (with ``.hydra/config.yaml`` and ``.hydra/overrides.yaml`` as a Hydra job would)
and the same numbers as alone (same config, same seed: the filter's numbers do not depend on
what ran before in the process).
"""

from __future__ import annotations

import json
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from datasets.atomic import atomic_write_text
from eval.results import clear_failure, record_failure
from models.errors import EstimationError

if TYPE_CHECKING:
    from datasets.types import Episode
    from eval.sweeper import PlannedRun

BATCH_VERSION = 1


def run_one(
    plain: dict[str, Any],
    out_dir: str | Path,
    *,
    episodes: dict[str, Episode] | None = None,
) -> float | None:
    """One run of a sweep (see the module docstring); its path RMSE, or None.

    ``episodes`` caches datasets by their config, for the runs of a batch.
    """
    from eval import interrupt
    from eval.sweep import resume_status

    output = plain.setdefault("output", {})
    if output.get("resume", True):
        status = resume_status(out_dir, plain, invalidate_stale=True)
        if status.skip:
            print(f"skipped: {out_dir} already holds a finished run of this config")
            return status.path_rmse
        # (a finished run of another config there: the sweeper printed the note)
    if output.get("progress", "auto") == "auto":
        output["progress"] = False  # one sweep-level bar (eval.sweep) instead of one per run
    clear_failure(out_dir)
    try:
        from eval.runner import format_summary, run

        episode = None
        if episodes is not None:
            from eval import wiring

            key = json.dumps(plain.get("dataset"), sort_keys=True, default=str)
            if key not in episodes:
                episodes[key] = wiring.build_dataset(plain["dataset"])
            episode = episodes[key]
        with interrupt.armed():
            result = run(plain, out_dir, episode=episode)
            interrupt.check()
    except EstimationError as exc:
        record_failure(out_dir, str(exc), kind="bad_input", config=plain)
        print(f"failed: {out_dir}: error: {exc}", file=sys.stderr)
        return None
    except Exception as exc:  # a bug, a filter that blew up: recorded, the sweep goes on
        text = f"{type(exc).__name__}: {exc}".strip().splitlines()[0]
        record_failure(out_dir, text, kind="error", traceback=traceback.format_exc(), config=plain)
        print(f"failed: {out_dir}: {text}", file=sys.stderr)
        return None
    print(format_summary(result.metrics, out_dir))
    value = result.metrics["path_rmse"]
    return float(value) if value is not None else None


def write_batches(
    sweep_dir: Path, runs: Sequence[PlannedRun], per_job: int, *, first: int = 0
) -> list[list[str]]:
    """Write the batch files of ``runs`` (``per_job`` runs each, grouped by dataset) and return
    the overrides of one launched job per file."""
    order = sorted(range(len(runs)), key=lambda i: (runs[i].dataset_key, i))
    jobs = []
    folder = sweep_dir / ".batches"
    for b, start in enumerate(range(0, len(order), per_job)):
        chunk = [runs[i] for i in order[start : start + per_job]]
        name = f"{first + b:06d}"
        spec = {
            "version": BATCH_VERSION,
            "runs": [
                {
                    "out_dir": str(r.out_dir),
                    "overrides": list(r.overrides),
                    "config": r.config,
                }
                for r in chunk
            ],
        }
        path = (folder / f"{name}.json").resolve()
        atomic_write_text(path, json.dumps(spec, default=str) + "\n")
        jobs.append([f"+sweep_batch={path}", f"hydra.sweep.subdir={'.batches'}/{name}"])
    return jobs


def _hydra_files(out_dir: Path, cfg: dict[str, Any], overrides: list[str]) -> None:
    import yaml

    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml's, where installed
    hydra_dir = out_dir / ".hydra"
    text = yaml.dump(cfg, Dumper=dumper, sort_keys=False)
    atomic_write_text(hydra_dir / "config.yaml", text, fsync=False)
    text = yaml.dump(overrides, Dumper=dumper)
    atomic_write_text(hydra_dir / "overrides.yaml", text, fsync=False)


def run_batch(spec_path: str | Path) -> int:
    """Run every run of a batch file (see the module docstring); the number that failed."""
    from eval.results import load_failure

    spec = json.loads(Path(spec_path).read_text())
    if spec.get("version") != BATCH_VERSION:
        raise ValueError(f"{spec_path}: unknown batch file version {spec.get('version')!r}")
    episodes: dict[str, Episode] = {}
    failed = 0
    for item in spec["runs"]:
        out = Path(item["out_dir"])
        cfg = item["config"]
        _hydra_files(out, cfg, list(item["overrides"]))
        run_one(cfg, out, episodes=episodes)
        failed += load_failure(out) is not None
    return failed
