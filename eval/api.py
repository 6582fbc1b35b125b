"""The Python API: one call runs a configuration in memory, as ``python -m eval`` would.

Recommended import: ``from eval import api``.

::

    from eval import api

    out = api.run(["estimator=pf", "particles=1000"])       # the CLI's overrides
    out.metrics["path_rmse"], out.steps.head(), out.snapshots[0].particles
    cfg = api.config(["estimator=ukf", "start=known"])      # the resolved config, a plain dict
    cfg["estimator"]["alpha"] = 0.5
    out = api.run(cfg)                                      # or edit it and run it
    out.save("outputs/my_run")                              # files only when asked

:func:`config` composes the same config tree with the same checks as the command line (an
unknown key or option is a :class:`~eval.overrides.OverrideError` naming the valid choices), so
the same overrides give the same config and :func:`run` gives the CLI's numbers for it. Nothing
is written and nothing is printed unless asked (``progress``, :meth:`RunOutput.save`).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from estimators.base import Snapshot
from estimators.run import FilterResult
from eval.results import RunResult, save_run


@dataclass(frozen=True, kw_only=True)
class RunOutput:
    """What one run produced, in memory.

    ``metrics``: the summary (what ``metrics.json`` holds, without ``config``); ``steps``: one
    row per time step (``steps.csv``); ``snapshots``: step -> belief (particles and weights, or
    a Gaussian) every ``output.snapshot_every`` steps; ``filter``: the estimator's per-step
    arrays (full state, covariances); ``config``: the resolved config that was run.
    """

    metrics: dict[str, Any]
    steps: pd.DataFrame
    snapshots: dict[int, Snapshot]
    filter: FilterResult
    config: dict[str, Any]
    result: RunResult

    @property
    def path_rmse(self) -> float | None:
        """RMSE of the distance to the expected path (m; ``None`` without one)."""
        return self.metrics.get("path_rmse")

    @property
    def ate_rmse(self) -> float | None:
        """RMSE of the position error to ground truth (m; ``None`` without truth)."""
        return self.metrics.get("ate_rmse")

    def save(self, out_dir: str | Path, *, plots: bool = False) -> Path:
        """Write the run as ``python -m eval`` does (``metrics.json``, ``steps.csv``,
        ``belief.npz``; the figures with ``plots=True``); reports can then read it."""
        from eval.runner import write_plots

        out = Path(out_dir)
        if plots:
            write_plots(self.result, out)
        save_run(self.result, out)
        return out


def config(
    overrides: Sequence[str] = (), *, config_dir: str | Path | None = None
) -> dict[str, Any]:
    """The resolved config of ``python -m eval <overrides>`` as a plain dict (``config_dir``:
    a config folder of your own, as ``--config-dir``)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    from eval import paths
    from eval.overrides import check_overrides, first_line

    if isinstance(overrides, str):
        raise TypeError("overrides must be a list of strings, e.g. ['estimator=pf']")
    args = [*(["--config-dir", str(config_dir)] if config_dir else []), *overrides]
    checked = check_overrides(args)
    extra = [f"hydra.searchpath=[file://{Path(config_dir).resolve()}]"] if config_dir else []
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(paths.config_dir()), version_base="1.3"):
            cfg = compose("config", overrides=[*checked, *extra])
            try:
                plain = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
            except Exception as exc:
                from eval.wiring import ConfigError

                raise ConfigError(f"config: {first_line(exc)}") from None
    finally:
        GlobalHydra.instance().clear()
    assert isinstance(plain, dict)
    plain.pop("hydra", None)
    return {str(k): v for k, v in plain.items()}


def run(
    cfg: Mapping[str, Any] | Sequence[str] | None = None,
    *,
    config_dir: str | Path | None = None,
    progress: bool = False,
) -> RunOutput:
    """Run a config (a dict such as :func:`config` returns) or the CLI's ``overrides``.

    Same config, same numbers as ``python -m eval``; nothing is written (see
    :meth:`RunOutput.save`).
    """
    from eval.runner import execute

    if cfg is None or (isinstance(cfg, Sequence) and not isinstance(cfg, str | bytes)):
        plain = config(list(cfg or []), config_dir=config_dir)
    elif isinstance(cfg, Mapping):
        plain = _plain(cfg)
    else:
        raise TypeError(f"run() takes a config mapping or a list of overrides, got {cfg!r}")
    plain = copy.deepcopy(plain)
    output = plain.setdefault("output", {})
    output["progress"] = bool(progress)
    done = execute(plain)
    result, fr = done.result, done.filter_result
    metrics = {k: v for k, v in result.metrics.items() if k != "config"}
    return RunOutput(
        metrics=metrics,
        steps=result.steps,
        snapshots=dict(fr.snapshots),
        filter=fr,
        config=plain,
        result=result,
    )


def _plain(cfg: Mapping[str, Any]) -> dict[str, Any]:
    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            out = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
            assert isinstance(out, dict)
            out.pop("hydra", None)
            return {str(k): v for k, v in out.items()}
    except ImportError:  # pragma: no cover - omegaconf is a dependency
        pass
    return {str(k): copy.deepcopy(v) for k, v in cfg.items()}
