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


def evaluate(cfg: dict[str, Any], train: list[dict[str, Any]], seeds: list[int], objective: str):
    """Per (dataset index, seed): the objective of ``cfg`` (``FAILED`` where a run fails).

    Returns ``(mean, rows)`` with ``rows`` a list of ``{"dataset", "seed", "value"}``."""
    from eval import wiring
    from eval.runner import execute

    rows: list[dict[str, Any]] = []
    for i, override in enumerate(train):
        ds_cfg = merged_dataset(cfg["dataset"], override)
        key = json.dumps(ds_cfg, sort_keys=True)
        if key not in _EPISODES:
            _EPISODES[key] = wiring.build_dataset(ds_cfg)
        values: list[float] = []
        for j, seed in enumerate(seeds):
            if j >= 2 and len(values) >= 2 and values[0] == values[1]:
                break  # deterministic: more seeds repeat the same run
            run_cfg = {**cfg, "dataset": ds_cfg, "seed": int(seed)}
            try:
                m = execute(run_cfg, episode=_EPISODES[key]).result.metrics
                value = score(m, objective)
            except EstimationError as exc:
                print(f"trial run failed ({exc}); scored {FAILED:g}", file=sys.stderr)
                value = FAILED
            if not math.isfinite(value):
                value = FAILED
            values.append(value)
            rows.append({"dataset": i, "seed": int(seed), "value": value})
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
