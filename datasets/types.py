"""Typed, validated data that every estimator steps through.

Recommended import: ``from datasets.types import Episode, Scenario``.

An :class:`Episode` is a time-ordered stream of steps. Step ``k`` carries the time ``t[k]``, the
time since the previous step ``dt[k]`` (0 for the first step), a control ``controls[k]`` (what the
motion model consumes) and a ``(K, r)`` array ``measurements[k]`` of raw measurement rows (``K = 0``
when nothing was measured). Fixed-rate logs are the special case of constant ``dt``; event streams
(odometry between camera frames) use the same type with irregular ``dt``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from models.arrays import FloatArray
from models.errors import EstimationError

#: The seed scenario (report, Sec. I): pylon at (5, -5), clockwise 10 m square from the origin.
SEED_LANDMARKS = ((5.0, -5.0),)
SEED_EXPECTED_PATH = ((0.0, 0.0), (10.0, 0.0), (10.0, -10.0), (0.0, -10.0), (0.0, 0.0))
SEED_START_POSE = (0.0, 0.0, 0.0)


class DatasetError(EstimationError):
    """A data file is missing, malformed or not what its loader expects (exit code 2)."""


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """The map and the task: landmarks ``(L, 2)``, expected path ``(P, 2)``, start pose ``(3,)``.

    ``expected_path`` is optional (``None``: the dataset has no expected path, e.g. MRCLAM; then
    ``path_rmse`` is null and the path is not drawn). ``landmark_ids`` names the landmarks (row
    ``i`` of ``landmarks`` is subject ``landmark_ids[i]``). ``area`` ``(xmin, xmax, ymin, ymax)``
    is where the robot may be, for an unknown start when there is no expected path.
    """

    landmarks: FloatArray
    expected_path: FloatArray | None = None
    start_pose: FloatArray
    landmark_ids: tuple[int, ...] | None = None
    area: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        lm = np.asarray(self.landmarks, dtype=np.float64).reshape(-1, 2)
        start = np.asarray(self.start_pose, dtype=np.float64)
        checks: list[tuple[str, FloatArray]] = [("landmarks", lm), ("start_pose", start)]
        if self.expected_path is not None:
            path = np.asarray(self.expected_path, dtype=np.float64)
            if path.ndim != 2 or path.shape[1] != 2 or path.shape[0] < 2:
                raise DatasetError("expected_path must be a list of at least two [x, y] points")
            checks.append(("expected_path", path))
            object.__setattr__(self, "expected_path", path)
        if start.shape != (3,):
            raise DatasetError("start_pose must be [x, y, yaw]")
        if self.landmark_ids is not None and len(self.landmark_ids) != len(lm):
            raise DatasetError("landmark_ids must name every landmark")
        if self.area is not None:
            xmin, xmax, ymin, ymax = (float(v) for v in self.area)
            if not (xmax > xmin and ymax > ymin):
                raise DatasetError(f"area must be (xmin, xmax, ymin, ymax), got {self.area}")
        for name, arr in checks:
            if not np.all(np.isfinite(arr)):
                raise DatasetError(f"{name} must be finite numbers")
        object.__setattr__(self, "landmarks", lm)
        object.__setattr__(self, "start_pose", start)

    @property
    def has_expected_path(self) -> bool:
        return self.expected_path is not None

    @property
    def path_length(self) -> float:
        """Length of the expected path (m); NaN when there is none."""
        if self.expected_path is None:
            return float("nan")
        return float(np.sum(np.hypot(*np.diff(self.expected_path, axis=0).T)))

    @classmethod
    def seed(cls) -> Scenario:
        return cls(
            landmarks=np.array(SEED_LANDMARKS),
            expected_path=np.array(SEED_EXPECTED_PATH),
            start_pose=np.array(SEED_START_POSE),
        )


@dataclass(frozen=True, kw_only=True)
class Episode:
    """One recorded or simulated run.

    Attributes
    ----------
    name : str
        Short name (file stem or ``sim-seed3``).
    source : str
        Where it came from (a path or a simulator description).
    t, dt : (T,) arrays
        Step times (s) and time since the previous step (s; ``dt[0] = 0``).
    controls : sequence of arrays
        ``controls[k]`` is the motion model's input at step ``k``.
    measurements : sequence of (K_k, r) arrays
        Raw measurement rows at step ``k``.
    truth : (T, 3) array or None
        Ground-truth pose ``[x, y, yaw]`` where known (NaN rows where truth is missing).
    gps : (T, 2) array or None
        GPS positions in the global frame (coarse reference).
    scenario : Scenario
        Landmarks, expected path, start pose.
    nominal_dt : float
        The log's nominal step (the report's dt of eq. 2).
    first_yaw : float
        The first compass reading (the unknown start takes its yaw from it); NaN when the
        dataset has no compass (an unknown start then draws the yaw uniformly).
    kind : str
        The sensor suite: ``"pylon"`` (seed scenario) or another adapter's name.
    """

    name: str
    source: str
    t: FloatArray
    dt: FloatArray
    controls: Sequence[FloatArray] | FloatArray
    measurements: Sequence[FloatArray]
    scenario: Scenario
    truth: FloatArray | None = None
    gps: FloatArray | None = None
    nominal_dt: float = 0.1
    first_yaw: float = 0.0
    kind: str = "pylon"
    extras: dict[str, FloatArray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.t)
        if n == 0:
            raise DatasetError(f"{self.source}: no time steps")
        if len(self.dt) != n or len(self.controls) != n or len(self.measurements) != n:
            raise DatasetError(f"{self.source}: t, dt, controls and measurements differ in length")
        if self.truth is not None and np.shape(self.truth) != (n, 3):
            raise DatasetError(f"{self.source}: truth must be (T, 3)")

    @property
    def n_steps(self) -> int:
        return len(self.t)

    @property
    def has_truth(self) -> bool:
        return self.truth is not None and bool(np.any(np.isfinite(self.truth[:, 0])))
