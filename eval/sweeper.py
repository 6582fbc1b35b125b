"""The sweep planner behind ``hydra/sweeper=resume`` (the default of ``python -m eval -m``).

Recommended import: ``from eval.sweeper import Planner, run_sweep``.

Hydra's basic sweeper hands every combination to the launcher, which starts a job (a process
with joblib, an array task with SLURM) that composes its config, imports the whole stack and
only then finds its run already finished. This module decides in the sweeping process, before
any job starts:

* :class:`Planner` computes each combination's run directory and resolved config. Hydra
  composes one config per distinct set of *structural* overrides (config groups, ``+``/``~``
  keys); the plain ``key=value`` overrides of the other combinations are applied to a copy of
  it with Hydra's own override code, which is what composing would do (tested against full
  composition), at about a millisecond per run instead of tens.
* :func:`run_sweep` drops the runs whose directory already holds a finished run of the same
  config (:func:`eval.sweep.resume_status`), launches the rest through the configured launcher
  (one job per run, or ``runs_per_job`` runs per job: :mod:`eval.batch`), records a failure
  for every launched run that left neither a result nor a failure record (its worker died),
  and carries on with the next batch when a launcher call fails.

A run that fails writes ``failed.json`` into its directory (:func:`eval.results.record_failure`)
and is retried by the next repetition of the command; the report lists the failures.
"""

from __future__ import annotations

import copy
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf, open_dict, read_write

from eval.results import FAILED_FILE, is_complete, load_failure, record_failure

#: Where the sweep keeps the specifications of batched jobs (hidden: the report skips it).
BATCH_DIR = ".batches"


@dataclass(frozen=True)
class PlannedRun:
    """One combination of a sweep: its overrides, run directory and resolved config."""

    overrides: tuple[str, ...]
    out_dir: Path
    config: dict[str, Any]
    finished: bool
    note: str | None = None

    @property
    def dataset_key(self) -> str:
        return json.dumps(self.config.get("dataset"), sort_keys=True, default=str)


class Planner:
    """Compose the configs of a sweep's combinations cheaply (see the module docstring).

    ``config_loader`` and ``master_config`` are the sweeper's (Hydra's ``HydraContext``
    loader and the multirun's config).
    """

    def __init__(self, config_loader: Any, master_config: DictConfig) -> None:
        from hydra.core.override_parser.overrides_parser import OverridesParser

        self.loader = config_loader
        self.master = master_config
        self.parser = OverridesParser.create(config_loader=config_loader)
        self._bases: dict[tuple[Any, ...], _Base] = {}
        self._groups: dict[str, bool] = {}
        self._parsed: dict[str, Any] = {}
        self.compositions = 0  # full Hydra compositions done (one per structural variant)
        raw = OmegaConf.to_container(master_config.hydra.sweep, resolve=False)
        assert isinstance(raw, dict)
        subdir = str(raw.get("subdir"))
        #: A subdir that names jobs by number maps a combination to a directory only through
        #: its position in the sweep: dropping finished runs would renumber the rest.
        self.stable_dirs = "hydra.job.num" not in subdir and "hydra.job.id" not in subdir
        self.sweep_dir = Path(str(master_config.hydra.sweep.dir))

    def _parse(self, overrides: Sequence[str]) -> list[Any]:
        """Hydra's parsed overrides; each distinct string is parsed once (a sweep repeats
        the same few values across thousands of combinations)."""
        missing = [s for s in overrides if s not in self._parsed]
        if missing:
            for s, ov in zip(missing, self.parser.parse_overrides(missing), strict=True):
                self._parsed[s] = ov
        return [self._parsed[s] for s in overrides]

    def _is_value(self, ov: Any) -> bool:
        """Whether ``ov`` is a plain ``key=value`` change of a config value (not a group)."""
        from hydra.core.override_parser.types import OverrideType

        key = ov.key_or_group
        if ov.type != OverrideType.CHANGE or ov.package is not None or key.startswith("hydra"):
            return False
        value = ov.value()
        if not (value is None or isinstance(value, str | int | float | bool)):
            return False
        if key not in self._groups:
            self._groups[key] = bool(self.loader.repository.group_exists(key))
        return not self._groups[key]

    def compose(self, overrides: Sequence[str]) -> tuple[Path, dict[str, Any]]:
        """Run directory and resolved task config of one combination."""
        parsed = self._parse(overrides)
        values = [ov for ov in parsed if self._is_value(ov)]
        structure = tuple(ov.input_line for ov in parsed if not self._is_value(ov))
        key = (structure, tuple(sorted(ov.key_or_group for ov in values)))
        base = self._bases.get(key)
        if base is None:
            cfg = self.loader.load_sweep_config(self.master, list(overrides))
            self.compositions += 1
            base = self._bases[key] = _Base.of(cfg, [ov.key_or_group for ov in values])
            return self.sweep_dir / str(cfg.hydra.sweep.subdir), task_config(cfg)
        task = [ov for ov in parsed if not str(ov.input_line).startswith("hydra.")]
        if base.fast:  # no interpolation, untyped values: set them on the resolved dict
            plain = copy.deepcopy(base.plain)
            for ov in values:
                _set_path(plain, ov.key_or_group, ov.value())
            return self.sweep_dir / base.dirname(task), plain
        cfg = copy.deepcopy(base.cfg)
        with read_write(cfg), open_dict(cfg):
            from hydra._internal.config_loader_impl import ConfigLoaderImpl

            ConfigLoaderImpl._apply_overrides_to_config(values, cfg)
            cfg.hydra.overrides.task = [ov.input_line for ov in task]
            cfg.hydra.job.override_dirname = base.dirname(task)
        return self.sweep_dir / str(cfg.hydra.sweep.subdir), task_config(cfg)

    def plan(self, batch: Sequence[Sequence[str]]) -> list[PlannedRun]:
        """Each combination of ``batch`` with its directory, config and resume decision."""
        from eval.sweep import resume_status

        runs = []
        for overrides in batch:
            out_dir, cfg = self.compose(overrides)
            resume = bool((cfg.get("output") or {}).get("resume", True)) and self.stable_dirs
            status = resume_status(out_dir, cfg) if resume else None
            runs.append(
                PlannedRun(
                    overrides=tuple(overrides),
                    out_dir=out_dir,
                    config=cfg,
                    finished=bool(status and status.skip),
                    note=status.note if status else None,
                )
            )
        return runs


_OVERRIDE_DIRNAME = "${hydra.job.override_dirname}"


@dataclass
class _Base:
    """A composed config that combinations differing only in plain values share."""

    cfg: DictConfig
    plain: dict[str, Any]
    fast: bool
    kv_sep: str
    item_sep: str
    exclude_keys: list[str]

    @staticmethod
    def of(cfg: DictConfig, value_keys: Sequence[str]) -> _Base:
        from omegaconf.nodes import AnyNode

        od = cfg.hydra.job.config.override_dirname
        raw_subdir = OmegaConf.to_container(cfg.hydra.sweep, resolve=False)
        assert isinstance(raw_subdir, dict)
        keys = [k for k in cfg if k != "hydra"]
        unresolved = OmegaConf.to_container(OmegaConf.masked_copy(cfg, keys), resolve=False)  # type: ignore[arg-type]
        fast = raw_subdir.get("subdir") == _OVERRIDE_DIRNAME and "${" not in json.dumps(unresolved)
        for key in value_keys:  # a typed node converts what it is given: compose those
            parent, _, leaf = key.rpartition(".")
            node = OmegaConf.select(cfg, parent) if parent else cfg
            child = node._get_node(leaf) if isinstance(node, DictConfig) else None
            fast = fast and isinstance(child, AnyNode)
        return _Base(
            cfg=cfg,
            plain=task_config(cfg),
            fast=fast,
            kv_sep=str(od.kv_sep),
            item_sep=str(od.item_sep),
            exclude_keys=[str(k) for k in od.exclude_keys],
        )

    def dirname(self, task_overrides: Sequence[Any]) -> str:
        """``hydra.job.override_dirname`` of these (parsed) task overrides."""
        from hydra._internal.config_loader_impl import get_overrides_dirname

        return get_overrides_dirname(
            overrides=list(task_overrides),
            kv_sep=self.kv_sep,
            item_sep=self.item_sep,
            exclude_keys=self.exclude_keys,
        )


def _set_path(d: dict[str, Any], dotted: str, value: Any) -> None:
    *parents, leaf = dotted.split(".")
    for p in parents:
        d = d[p]
    d[leaf] = value


def task_config(cfg: DictConfig) -> dict[str, Any]:
    """The resolved config a job's task function sees (the composed config without ``hydra``)."""
    keys = [k for k in cfg if k != "hydra"]
    task = OmegaConf.masked_copy(cfg, keys)  # type: ignore[arg-type]
    plain = OmegaConf.to_container(task, resolve=True, throw_on_missing=False)
    assert isinstance(plain, dict)
    return plain  # type: ignore[return-value]


# -- running a sweep ----------------------------------------------------------------------------


@dataclass
class SweepOutcome:
    """What a sweep did: runs finished before it, run by it, failed (directories)."""

    total: int = 0
    skipped: int = 0
    launched: int = 0
    failed: list[Path] = field(default_factory=list)
    plan_s: float = 0.0


#: The outcome of the last sweep run in this process (read by ``python -m eval`` for its exit
#: code and by the sweep callback for its summary).
LAST_OUTCOME: SweepOutcome | None = None


def _failure_text(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}".strip()
    return text.splitlines()[0] if text else type(exc).__name__


def check_launched(runs: Sequence[PlannedRun], results: Sequence[Any] | None, error: str) -> None:
    """After a launch: every run that left neither a finished run nor a failure record gets
    one (kind ``lost``), with the job's own exception where the launcher returned it."""
    from hydra.core.utils import JobStatus

    by_dir: dict[Path, Any] = {}
    for r in results or ():
        wd = getattr(r, "hydra_cfg", None)
        out = OmegaConf.select(wd, "hydra.runtime.output_dir") if wd is not None else None
        if out is not None:
            by_dir[Path(str(out)).resolve()] = r
    for run in runs:
        if is_complete(run.out_dir) or (run.out_dir / FAILED_FILE).exists():
            continue
        ret = by_dir.get(run.out_dir.resolve())
        reason = error
        kind = "lost"
        if ret is not None and ret.status == JobStatus.FAILED:
            exc = ret._return_value
            reason, kind = _failure_text(exc), "error"
        record_failure(
            run.out_dir,
            reason or "the job ended without writing a result (its worker died or was killed)",
            kind=kind,
            config=run.config,
        )


def run_sweep(sweeper: Any, arguments: list[str]) -> list[Sequence[Any]]:
    """The body of :class:`ResumeSweeper.sweep` (see the module docstring)."""
    global LAST_OUTCOME
    from hydra.core.override_parser.overrides_parser import OverridesParser

    assert sweeper.config is not None and sweeper.launcher is not None
    params_conf = sweeper._parse_config()
    params_conf.extend(arguments)
    parser = OverridesParser.create(config_loader=sweeper.hydra_context.config_loader)
    sweeper.overrides = sweeper.split_arguments(
        parser.parse_overrides(params_conf), sweeper.max_batch_size
    )
    sweep_dir = Path(str(sweeper.config.hydra.sweep.dir))
    sweep_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(sweeper.config, sweep_dir / "multirun.yaml")
    planner = Planner(sweeper.hydra_context.config_loader, sweeper.config)
    outcome = SweepOutcome()
    LAST_OUTCOME = outcome
    per_job = max(int(sweeper.runs_per_job or 1), 1)
    returns: list[Sequence[Any]] = []
    job_idx = 0
    while not sweeper.is_done():
        batch = sweeper.get_job_batch()
        tic = time.perf_counter()
        planned = planner.plan(batch)
        outcome.plan_s += time.perf_counter() - tic
        pending = [p for p in planned if not p.finished]
        outcome.total += len(planned)
        outcome.skipped += len(planned) - len(pending)
        for p in pending:
            if p.note:
                print(p.note, file=sys.stderr)
        if pending:
            if per_job > 1:
                from eval.batch import write_batches

                jobs = write_batches(sweep_dir, pending, per_job, first=job_idx)
            else:
                jobs = [list(p.overrides) for p in pending]
            results: Sequence[Any] | None = None
            error = ""
            try:
                results = sweeper.launcher.launch(jobs, initial_job_idx=job_idx)
            except Exception as exc:  # a worker killed, a cluster refusing jobs: go on
                error = f"the launcher failed: {_failure_text(exc)}"
                print(f"error: {error}", file=sys.stderr)
            check_launched(pending, results if per_job == 1 else None, error)
            job_idx += len(jobs)
            outcome.launched += len(pending)
            if results is not None:
                returns.append(results)
        outcome.failed += [p.out_dir for p in pending if load_failure(p.out_dir) is not None]
    print(
        f"sweep: {outcome.total} runs, {outcome.skipped} already finished, "
        f"{outcome.launched} launched, {len(outcome.failed)} failed "
        f"(planned in {outcome.plan_s:.2f} s, {planner.compositions} config compositions)"
    )
    return returns
