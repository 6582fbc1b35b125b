"""The objective of one tuning trial, as a Hydra app for the Optuna sweeper.

Recommended use: through ``python -m eval.tune`` (which writes the command); by hand::

    python -m eval.tune_objective -m hydra/sweeper=optuna +search/motion=unicycle \\
        +tune.train='[{robot: 1}, {robot: 2}]' +tune.seeds='[0, 1]' experiment=mrclam

It composes the same config as ``python -m eval`` plus a ``tune`` node: ``train`` (a list of
dataset overrides, each merged onto ``dataset``), ``seeds`` (filter seeds) and ``objective``
(``ate_rmse``, ``path_rmse`` or ``nll``). It runs the trial's configuration on every training
dataset and seed in memory (no run files; each dataset is read once per process) and returns
the mean objective, which the sweeper minimises. ``nll`` is the negative mean predictive
log-likelihood per measurement row, for data with neither ground truth nor an expected path.

A deterministic filter (every seed gives the same objective, as Kalman filters do) is run at
the first two seeds only. A run that fails (a diverged filter, a parameter its model rejects)
scores :data:`FAILED`, so the search moves away from it instead of stopping. Each trial writes
``objective.json`` (the value per dataset and seed, and the CPU time its runs took) into its
Hydra job directory.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from models.errors import EstimationError

#: The score of a configuration that fails to run (far above any error in metres).
FAILED = 1.0e6
OBJECTIVES = ("ate_rmse", "path_rmse", "nll")

_EPISODES: dict[str, Any] = {}


def merged_dataset(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """The dataset config ``base`` with the keys of one training/test entry replaced."""
    return {**base, **override}


def score(metrics: dict[str, Any], objective: str) -> float:
    """The objective of one run's metrics; NaN where the run has no such reference."""
    if objective == "nll":
        value = metrics.get("mean_log_likelihood_per_row")
        return -float(value) if value is not None else math.nan
    value = metrics.get(objective)
    return float(value) if value is not None else math.nan


def _timed(fn: Callable[..., Any], args: tuple[Any, ...]) -> tuple[Any, float]:
    t = time.process_time()
    out = fn(*args)
    return out, time.process_time() - t


class Workers:
    """Worker processes (``spawn``ed) for independent runs, and the CPU time their tasks took
    (which the parent's own and children's times do not show until the workers exit).

    ``map(fn, arglists)`` runs ``fn(*args)`` for every ``args`` and returns the results in
    order; ``fn`` must be a module-level function."""

    def __init__(self, n: int) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.n = n
        self.cpu_s = 0.0
        self._pool = ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn"))

    def map(self, fn: Callable[..., Any], arglists: list[tuple[Any, ...]]) -> list[Any]:
        futures = [self._pool.submit(_timed, fn, a) for a in arglists]
        out = []
        for f in futures:
            value, cpu = f.result()
            self.cpu_s += cpu
            out.append(value)
        return out

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


def episode_of(ds_cfg: dict[str, Any]) -> Any:
    """The dataset ``ds_cfg`` describes, read once per process."""
    from eval import wiring

    key = json.dumps(ds_cfg, sort_keys=True)
    if key not in _EPISODES:
        _EPISODES[key] = wiring.build_dataset(ds_cfg)
    return _EPISODES[key]


def run_value(cfg: dict[str, Any], override: dict[str, Any], seed: int, objective: str) -> float:
    """The objective of ``cfg`` on one dataset entry and filter seed (``FAILED`` where the run
    fails or has no such reference)."""
    from eval.runner import execute

    ds_cfg = merged_dataset(cfg["dataset"], override)
    run_cfg = {**cfg, "dataset": ds_cfg, "seed": int(seed)}
    try:
        value = score(execute(run_cfg, episode=episode_of(ds_cfg)).result.metrics, objective)
    except EstimationError as exc:
        print(f"trial run failed ({exc}); scored {FAILED:g}", file=sys.stderr)
        value = FAILED
    return value if math.isfinite(value) else FAILED


def evaluate(
    cfg: dict[str, Any],
    train: list[dict[str, Any]],
    seeds: list[int],
    objective: str,
    pool: Workers | None = None,
):
    """Per (dataset index, seed): the objective of ``cfg`` (``FAILED`` where a run fails).

    A dataset whose first two seeds give the same value (a deterministic filter) is not run at
    further seeds. ``pool``: run the dataset-seed pairs in these worker processes (the first
    two seeds of every dataset, then the rest where needed), else one after the other.

    Returns ``(mean, rows)`` with ``rows`` a list of ``{"dataset", "seed", "value"}``."""
    values: dict[tuple[int, int], float] = {}

    def run_all(pairs: list[tuple[int, int]]) -> None:
        if pool is None:
            for i, j in pairs:
                values[(i, j)] = run_value(cfg, train[i], seeds[j], objective)
        else:
            got = pool.map(run_value, [(cfg, train[i], seeds[j], objective) for i, j in pairs])
            values.update(zip(pairs, got, strict=True))

    def repeats(i: int) -> bool:
        return len(seeds) > 2 and values[(i, 0)] == values[(i, 1)]

    if pool is None:
        for i in range(len(train)):
            run_all([(i, j) for j in range(min(2, len(seeds)))])
            if not repeats(i):
                run_all([(i, j) for j in range(2, len(seeds))])
    else:
        run_all([(i, j) for i in range(len(train)) for j in range(min(2, len(seeds)))])
        run_all([(i, j) for i in range(len(train)) if not repeats(i) for j in range(2, len(seeds))])
    rows = [
        {"dataset": i, "seed": int(seeds[j]), "value": values[(i, j)]}
        for i in range(len(train))
        for j in range(len(seeds))
        if (i, j) in values
    ]
    mean = sum(r["value"] for r in rows) / len(rows) if rows else FAILED
    return mean, rows


@hydra.main(config_path="../configs", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float:
    plain = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
    assert isinstance(plain, dict)
    tune = plain.pop("tune", None) or {}
    train = list(tune.get("train") or [])
    seeds = [int(s) for s in (tune.get("seeds") or [0])]
    objective = str(tune.get("objective", "ate_rmse"))
    if not train or objective not in OBJECTIVES:
        print(
            "error: tune.train must list datasets and tune.objective be one of "
            f"{', '.join(OBJECTIVES)}",
            file=sys.stderr,
        )
        sys.exit(2)
    out = plain.setdefault("output", {})
    out.update(plots=False, progress=False, tum=False, animation=False)
    cpu0 = time.process_time()
    mean, rows = evaluate(plain, train, seeds, objective)  # type: ignore[arg-type]
    cpu = time.process_time() - cpu0
    job_dir = Path(HydraConfig.get().runtime.output_dir)
    job_dir.mkdir(parents=True, exist_ok=True)
    (job_dir / "objective.json").write_text(
        json.dumps({"objective": objective, "mean": mean, "cpu_s": cpu, "runs": rows}, indent=1)
        + "\n"
    )
    return float(mean)


if __name__ == "__main__":
    main()
