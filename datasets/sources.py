"""Dataset adapters with flat keyword parameters: the ``_target_`` of ``configs/dataset/*.yaml``.

Recommended import: ``from datasets import sources``.

A dataset adapter is any function ``(**params) -> Episode``; a user's own adapter (for their
own log format) is written the same way and named in a config file of their own (see
docs/how-to/plugins.md).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from datasets import DEFAULT_DATASET
from datasets.types import DatasetError, Episode


def csv(path: str | None = None, *, max_gap: float | None = None) -> Episode:
    """A log in the project's CSV format (``path=None``: the bundled default dataset)."""
    from datasets.csv_format import load_csv

    if max_gap is not None and (
        not isinstance(max_gap, int | float) or isinstance(max_gap, bool) or not max_gap > 0
    ):
        raise DatasetError(
            f"dataset.max_gap must be a number of seconds > 0 or null, got {max_gap!r}"
        )
    return load_csv(Path(path) if path else DEFAULT_DATASET, max_gap=max_gap)


def sim(*, seed: int = 0, **settings: Any) -> Episode:
    """The seed-scenario simulator; ``settings`` are :class:`~datasets.simulate.SimConfig`'s."""
    from datasets.simulate import SimConfig, simulate_episode

    if not isinstance(seed, int) or isinstance(seed, bool):
        raise DatasetError(f"dataset.seed must be an integer, got {seed!r}")
    valid = sorted(f.name for f in dataclasses.fields(SimConfig) if f.init)
    unknown = sorted(set(settings) - set(valid))
    if unknown:
        raise DatasetError(f"unknown key(s) {unknown}; valid: {', '.join(['seed', *valid])}")
    fixed: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in settings.items()}
    return simulate_episode(SimConfig(**fixed), seed=seed)


def mrclam(
    root: str,
    *,
    robot: int = 1,
    max_gap: float = 0.5,
    truncate_to_truth: bool = True,
    duration: float | None = None,
    odometry_delay: float = 0.0,
) -> Episode:
    """One robot of a UTIAS MRCLAM dataset folder (:mod:`datasets.mrclam`)."""
    from datasets.mrclam import MrclamOptions, load_mrclam

    options = MrclamOptions(
        max_gap=max_gap,
        truncate_to_truth=truncate_to_truth,
        duration=duration,
        odometry_delay=odometry_delay,
    )
    return load_mrclam(Path(root), robot=robot, options=options)
