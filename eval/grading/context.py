"""What a student's submission receives: :class:`SubmissionContext` (no ground truth, ever).

Recommended import: ``from eval.grading.context import SubmissionContext``.

A submission is a Python file (or a folder with ``__init__.py``) that defines::

    def make_estimator(context: SubmissionContext) -> Estimator: ...

returning an object with the project's estimator interface (:mod:`estimators.base`):
``reset(prior, rng)`` and ``step(dt, control, measurement) -> StepOutput`` (a ``state_space``
property is optional: without one the first three entries of ``StepOutput.mean`` are taken as
``x, y, yaw``). The harness calls ``make_estimator`` once per test, then ``reset`` with the
test's :class:`~estimators.base.Prior` and a seeded generator, then ``step`` once per time
step with that step's ``dt`` (s), control ``[compass_yaw, accel_x, accel_y]`` and ``(K, 2)``
lidar rows (``K = 0`` when the pylon was not seen).

The context holds what a student in the lab knows before the run, and nothing the run itself
decides (:func:`context_for`): the map (landmarks, the square to drive), ``dt``, the number of
steps and the kind of start. The start pose is given for a known start only (NaN for an unknown
start), and for an unknown start the expected path is the square as a closed loop from its
lowest-left corner, clockwise (so neither tells where or which way the robot set off).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from models.arrays import FloatArray


@dataclass(frozen=True, kw_only=True)
class SubmissionContext:
    """The settings and the map a submission is built with; everything it may know in advance.

    Attributes
    ----------
    particles : int
        The particle budget of this test (a PF should use at most this many particles; the
        wall-clock and CPU-time limits are what is enforced).
    dt : float
        The log's nominal time step (s); ``step`` receives the actual ``dt`` of each step.
    n_steps : int
        Number of time steps the test will feed (the report's eq. 2 uses it).
    landmarks : (L, 2) array
        Landmark (pylon) positions in the global frame, m.
    expected_path : (P, 2) array
        The polyline the robot is asked to drive, m (the path-error metric is measured to it);
        ``(0, 2)`` for a dataset with none (e.g. MRCLAM).
    start_pose : (3,) array
        The pose the robot is asked to start from ``[x, y, yaw]`` (m, m, rad) for a known
        start; NaN for an unknown start.
    start : str
        ``"known"`` or ``"unknown"``: the kind of the prior ``reset`` will receive.
    mean_speed : float
        Eq. (2): expected path length / (n_steps x dt), m/s (NaN without an expected path).
    kind : str
        The sensor suite (``Episode.kind``): ``"pylon"`` for the lab, e.g.
        ``"odometry_range_bearing"`` for MRCLAM.
    control_names, measurement_names : tuple of str
        What the entries of a control and of a measurement row are.
    test_name : str
        The rubric test being run (for the submission's own printing).
    options : dict
        Extra settings the rubric passes to every submission for this test.
    """

    particles: int
    dt: float
    n_steps: int
    landmarks: FloatArray
    expected_path: FloatArray
    start_pose: FloatArray
    start: str
    mean_speed: float
    control_names: tuple[str, ...] = ("compass_yaw", "accel_x", "accel_y")
    measurement_names: tuple[str, ...] = ("lidar_x", "lidar_y")
    kind: str = "pylon"
    test_name: str = ""
    options: dict[str, Any] = field(default_factory=dict)

    def to_message(self) -> dict[str, Any]:
        """A JSON-able dict (what the parent sends the child)."""
        return {
            "particles": self.particles,
            "dt": self.dt,
            "n_steps": self.n_steps,
            "landmarks": np.asarray(self.landmarks).tolist(),
            "expected_path": np.asarray(self.expected_path).tolist(),
            "start_pose": _finite_or_none(self.start_pose),
            "start": self.start,
            "mean_speed": self.mean_speed if np.isfinite(self.mean_speed) else None,
            "control_names": list(self.control_names),
            "measurement_names": list(self.measurement_names),
            "kind": self.kind,
            "test_name": self.test_name,
            "options": self.options,
        }

    @classmethod
    def from_message(cls, msg: dict[str, Any]) -> SubmissionContext:
        return cls(
            particles=int(msg["particles"]),
            dt=float(msg["dt"]),
            n_steps=int(msg["n_steps"]),
            landmarks=np.asarray(msg["landmarks"], dtype=np.float64).reshape(-1, 2),
            expected_path=np.asarray(msg["expected_path"], dtype=np.float64).reshape(-1, 2),
            start_pose=np.full(3, np.nan)
            if msg["start_pose"] is None
            else np.asarray(msg["start_pose"], dtype=np.float64).reshape(3),
            start=str(msg["start"]),
            mean_speed=float("nan") if msg["mean_speed"] is None else float(msg["mean_speed"]),
            control_names=tuple(msg["control_names"]),
            measurement_names=tuple(msg["measurement_names"]),
            kind=str(msg.get("kind", "pylon")),
            test_name=str(msg["test_name"]),
            options=dict(msg["options"]),
        )


def _finite_or_none(arr: FloatArray) -> list[float] | None:
    """A pose as a JSON list, or None when it is unknown (NaN): JSON has no NaN."""
    a = np.asarray(arr, dtype=np.float64)
    return a.tolist() if np.all(np.isfinite(a)) else None


#: What the entries of a control and of a measurement row are, per sensor suite.
SUITE_NAMES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "pylon": (("compass_yaw", "accel_x", "accel_y"), ("lidar_x", "lidar_y")),
    "odometry_range_bearing": (("dt", "v", "w"), ("landmark_index", "range", "bearing")),
}


def canonical_loop(path: FloatArray) -> FloatArray:
    """A closed polyline as the same loop from its lowest-left vertex, clockwise; an open
    polyline unchanged. The path-error metric is the same for both."""
    p = np.asarray(path, dtype=np.float64)
    if len(p) < 4 or not np.allclose(p[0], p[-1]):
        return p.copy()
    ring = p[:-1]
    area = 0.5 * float(
        np.sum(ring[:, 0] * np.roll(ring[:, 1], -1) - np.roll(ring[:, 0], -1) * ring[:, 1])
    )
    if area > 0:  # counter-clockwise: reverse
        ring = ring[::-1]
    first = int(np.lexsort((ring[:, 1], ring[:, 0]))[0])
    ring = np.roll(ring, -first, axis=0)
    return np.vstack([ring, ring[:1]])


def context_for(
    episode: Any,
    *,
    particles: int,
    start: str,
    test_name: str = "",
    options: dict[str, Any] | None = None,
) -> SubmissionContext:
    """The context of a test on ``episode`` (a :class:`~datasets.types.Episode`): only what a
    student knows before the run (see the module docstring)."""
    from models.motion import seed_mean_speed

    sc = episode.scenario
    path = np.empty((0, 2)) if sc.expected_path is None else np.asarray(sc.expected_path)
    start_pose = np.asarray(sc.start_pose, dtype=np.float64).copy()
    if start != "known":
        start_pose = np.full(3, np.nan)
        path = canonical_loop(path) if len(path) else path
    mean_speed = (
        seed_mean_speed(sc.path_length, episode.n_steps, episode.nominal_dt)
        if sc.expected_path is not None
        else float("nan")
    )
    controls, rows = SUITE_NAMES.get(episode.kind, ((), ()))
    return SubmissionContext(
        particles=particles,
        dt=float(episode.nominal_dt),
        n_steps=episode.n_steps,
        landmarks=np.asarray(sc.landmarks, dtype=np.float64).copy(),
        expected_path=path.copy(),
        start_pose=start_pose,
        start=start,
        mean_speed=mean_speed,
        control_names=controls,
        measurement_names=rows,
        kind=str(episode.kind),
        test_name=test_name,
        options=dict(options or {}),
    )
