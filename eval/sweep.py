"""Sweeps (``python -m eval -m ...``): resume, sweep-level progress, the report at the end.

Recommended import: ``from eval.sweep import resume_status, SweepCallback``.

* :func:`resume_status` decides whether a run directory already holds a finished run of the
  same configuration (then ``python -m eval`` skips it, so a repeated sweep only runs what is
  missing).
* :class:`SweepCallback` is a Hydra callback (configured in ``configs/config.yaml`` under
  ``hydra.callbacks.sweep``): on a terminal it shows one progress bar for the whole sweep, and at
  the end of the multirun it writes the sweep's report (:mod:`eval.report`).

This module is imported by Hydra in every run (callbacks are instantiated even for single runs),
so it imports nothing heavy at module level.
"""

from __future__ import annotations

import json
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from eval.results import FAILED_FILE, METRICS_FILE, _jsonable, finished_metrics

#: Config keys that do not change a run's numbers: ignored when deciding whether to resume.
NON_RESULT_KEYS = ("output",)


@dataclass(frozen=True)
class ResumeStatus:
    """``skip``: the directory holds a finished run of this config. ``note``: why not, if a
    finished run is there but was made with another config (it is then run again)."""

    skip: bool
    path_rmse: float | None = None
    note: str | None = None


def _result_config(cfg: dict[str, Any]) -> Any:
    """The part of a config that determines a run's numbers, JSON-normalised."""
    trimmed = {k: v for k, v in cfg.items() if k not in NON_RESULT_KEYS}
    return json.loads(json.dumps(_jsonable(trimmed), sort_keys=True))


def resume_status(
    out_dir: str | Path, cfg: dict[str, Any], *, invalidate_stale: bool = False
) -> ResumeStatus:
    """Whether ``out_dir`` already holds a finished run of ``cfg`` (``output.*`` aside).

    With ``invalidate_stale``, a finished run of *another* config there loses its
    ``metrics.json`` first, so a run interrupted while overwriting it never looks finished.
    """
    saved = finished_metrics(out_dir)
    if saved is None:
        return ResumeStatus(skip=False)
    saved_cfg = saved.get("config")
    if not isinstance(saved_cfg, dict) or _result_config(saved_cfg) != _result_config(cfg):
        if invalidate_stale:
            (Path(out_dir) / METRICS_FILE).unlink(missing_ok=True)
        return ResumeStatus(
            skip=False,
            note=f"note: {out_dir} holds a finished run of another config; running it again",
        )
    value = saved.get("path_rmse")
    return ResumeStatus(skip=True, path_rmse=float(value) if value is not None else None)


# -- sweep size and progress ------------------------------------------------------------------


def count_jobs(task_overrides: list[str]) -> int | None:
    """Number of jobs the basic sweeper makes of these overrides (None if it can't tell)."""
    try:
        from hydra.core.override_parser.overrides_parser import OverridesParser

        parsed = OverridesParser.create().parse_overrides(list(task_overrides))
        total = 1
        for ov in parsed:
            if ov.is_sweep_override():
                total *= len(list(ov.sweep_string_iterator()))
        return total
    except Exception:  # an exotic sweeper syntax: show a count without a total
        return None


def count_finished(sweep_dir: Path) -> int:
    """Finished runs under ``sweep_dir`` (``metrics.json`` is written last, atomically)."""
    return sum(1 for _ in sweep_dir.rglob(METRICS_FILE)) if sweep_dir.is_dir() else 0


class SweepProgress:
    """A tqdm bar for a whole sweep, fed by polling the sweep directory for finished runs.

    Polling works the same for every launcher (basic, joblib, submitit), since each finished
    run leaves its ``metrics.json`` there. Runs already finished before the sweep (a resumed
    sweep) count from the start.
    """

    def __init__(
        self, sweep_dir: Path, total: int | None, interval_s: float = 0.5, file: Any = None
    ) -> None:
        import shutil

        from tqdm import tqdm

        self.sweep_dir = sweep_dir
        self.total = total
        self.interval_s = interval_s
        start = count_finished(sweep_dir)
        cols, rows = shutil.get_terminal_size((100, 24))  # a terminal of unknown size: 100x24
        self._bar = tqdm(
            total=total,
            initial=min(start, total) if total else start,
            unit="run",
            desc="sweep",
            ncols=min(cols if cols > 0 else 100, 120),
            nrows=rows if rows > 0 else 24,
            file=file,
        )
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)
        self._thread.start()

    @property
    def count(self) -> int:
        """Finished runs counted so far (at most the total)."""
        return int(self._bar.n)

    def _update(self) -> None:
        done = count_finished(self.sweep_dir)
        if self.total:
            done = min(done, self.total)
        if done > self._bar.n:
            self._bar.update(done - self._bar.n)

    def _poll(self) -> None:
        while not self._stop.wait(self.interval_s):
            self._update()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self._update()
        self._bar.close()


def progress_enabled(setting: Any, stream: Any = None) -> bool:
    """``output.progress``: ``auto`` (or null) shows progress only on a terminal."""
    if setting in (None, "auto"):
        return bool(getattr(stream or sys.stderr, "isatty", lambda: False)())
    return bool(setting)


#: Written beside the report: :func:`report_stamp` of the runs it was made from.
REPORT_STAMP = ".report_stamp"


def report_stamp(sweep_dir: Path) -> str:
    """A digest of every result and failure file under ``sweep_dir`` (path, size, mtime): a
    repeated sweep that changed none of them keeps its report instead of rebuilding it."""
    import hashlib
    import os

    h = hashlib.sha256()
    report_files = ("report.md", "report.html", "results.csv")
    for name in report_files:
        h.update(f"{name}:{(sweep_dir / name).exists()}\n".encode())
    for root, dirs, files in os.walk(sweep_dir):
        dirs.sort()
        for f in sorted(files):
            if f in (METRICS_FILE, FAILED_FILE):
                st = os.stat(os.path.join(root, f))
                h.update(f"{root}/{f}:{st.st_size}:{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def _read(path: Path) -> str | None:
    try:
        return path.read_text()
    except OSError:
        return None


class SweepCallback(Callback):
    """Hydra callback: sweep-level progress bar and, at the end of a multirun, the report.

    ``report: false`` (``hydra.callbacks.sweep.report=false``) turns the report off.
    """

    def __init__(self, report: bool = True, progress: Any = "auto") -> None:
        self.report = report
        self.progress = progress
        self._bar: SweepProgress | None = None

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        setting = OmegaConf.select(config, "output.progress", default=self.progress)
        if not progress_enabled(setting):
            return
        total = count_jobs(list(OmegaConf.select(config, "hydra.overrides.task", default=[])))
        self._bar = SweepProgress(Path(str(config.hydra.sweep.dir)), total)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if not self.report:
            return
        sweep_dir = Path(str(config.hydra.sweep.dir))
        stamp = report_stamp(sweep_dir)
        stamp_file = sweep_dir / REPORT_STAMP
        from eval import sweeper

        outcome = sweeper.LAST_OUTCOME
        if outcome is not None and outcome.launched == 0 and _read(stamp_file) == stamp:
            print(f"report: {sweep_dir / 'report.html'} is up to date (no run changed)")
            return
        from eval.report import ReportError, write_report

        try:
            paths = write_report(sweep_dir)
        except ReportError as exc:
            print(f"error: report: {exc}", file=sys.stderr)
            return
        from datasets.atomic import atomic_write_text

        atomic_write_text(stamp_file, report_stamp(sweep_dir))
        print(f"report: {paths.html} ({paths.n_runs} runs; table {paths.csv})")

    def __getstate__(self) -> dict[str, Any]:
        # Launchers pickle callbacks into their workers; the bar (a thread) stays here.
        return {"report": self.report, "progress": self.progress, "_bar": None}
