"""The built-in parts that need the run's data: the prior (``start``) and the recovery region.

Recommended import: ``from eval import builtin``.

They are the ``_target_`` of ``configs/start/*.yaml`` and ``configs/recovery/*.yaml``; the run
supplies ``episode`` and ``region_points`` (see :mod:`eval.parts`). A user's own prior is a
function of the same shape: ``my_start(*, episode, **params) -> estimators.base.Prior``.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from datasets.types import Episode
from estimators.base import Prior
from estimators.recovery import Recovery, Region
from models.errors import EstimationError


def start(
    *,
    episode: Episode,
    kind: Literal["known", "unknown"],
    pose_std: tuple[float, float, float] = (0.01, 0.01, 0.01),
    margin: float = 1.0,
    yaw_std: float = 0.0,
) -> Prior:
    """``kind="known"``: the scenario's start pose (``pose_std``: the Kalman filters' initial
    standard deviations). ``kind="unknown"``: the expected path's bounding box (or, without
    one, the scenario's ``area``, else the landmarks' bounding box) plus ``margin`` (m), yaw
    from the first compass reading plus ``N(0, yaw_std^2)`` (uniform when the dataset has no
    compass: ``first_yaw`` is NaN)."""
    if kind == "known":
        std = tuple(float(v) for v in pose_std)
        if len(std) != 3 or min(std) < 0 or not all(np.isfinite(std)):
            raise EstimationError(f"start.pose_std must be three numbers >= 0, got {pose_std!r}")
        return Prior(
            kind="known", pose=episode.scenario.start_pose, pose_std=(std[0], std[1], std[2])
        )
    if kind != "unknown":
        raise EstimationError(f"start: kind must be 'known' or 'unknown', got {kind!r}")
    if not (np.isfinite(margin) and np.isfinite(yaw_std)) or margin < 0 or yaw_std < 0:
        raise EstimationError(f"start: margin and yaw_std must be >= 0, got {margin}, {yaw_std}")
    sc = episode.scenario
    if sc.expected_path is not None:
        lo, hi = sc.expected_path.min(axis=0) - margin, sc.expected_path.max(axis=0) + margin
    elif sc.area is not None:
        lo = np.array([sc.area[0], sc.area[2]]) - margin
        hi = np.array([sc.area[1], sc.area[3]]) + margin
    else:
        lo, hi = sc.landmarks.min(axis=0) - margin, sc.landmarks.max(axis=0) + margin
    no_compass = not np.isfinite(episode.first_yaw)
    pose = np.array([*(lo + hi) / 2, 0.0 if no_compass else episode.first_yaw])
    return Prior(
        kind="unknown",
        pose=pose,
        box=(lo[0], hi[0], lo[1], hi[1]),
        yaw_std=float(yaw_std),
        yaw_uniform=no_compass,
    )


def region_points(episode: Episode) -> np.ndarray:
    """The points a recovery region spans: landmarks, expected path and the scenario's area."""
    sc = episode.scenario
    points = [sc.landmarks]
    if sc.expected_path is not None:
        points.append(sc.expected_path)
    if sc.area is not None:
        points.append(np.array([[sc.area[0], sc.area[2]], [sc.area[1], sc.area[3]]]))
    return np.concatenate(points)


def recovery(*, region_points: Any, margin: float = 1.0, **options: Any) -> Recovery:
    """:class:`~estimators.recovery.Recovery` over the bounding box of ``region_points`` plus
    ``margin`` (m); ``options`` are the Recovery's own fields (``spread``, ``inject``, ...)."""
    import dataclasses

    valid = sorted(f.name for f in dataclasses.fields(Recovery) if f.init and f.name != "region")
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise EstimationError(f"unknown key(s) {unknown}; valid: {', '.join(['margin', *valid])}")
    if isinstance(margin, bool) or not isinstance(margin, int | float) or not margin >= 0:
        raise EstimationError(f"recovery.margin must be a number >= 0 (m), got {margin!r}")
    return Recovery(region=Region.around(region_points, float(margin)), **options)
