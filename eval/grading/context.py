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
        The polyline the robot is asked to drive, m (the path-error metric is measured to it).
    start_pose : (3,) array
        The pose the robot is asked to start from ``[x, y, yaw]`` (m, m, rad).
    start : str
        ``"known"`` or ``"unknown"``: the kind of the prior ``reset`` will receive.
    mean_speed : float
        Eq. (2): expected path length / (n_steps x dt), m/s.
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
            "start_pose": np.asarray(self.start_pose).tolist(),
            "start": self.start,
            "mean_speed": self.mean_speed,
            "control_names": list(self.control_names),
            "measurement_names": list(self.measurement_names),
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
            start_pose=np.asarray(msg["start_pose"], dtype=np.float64).reshape(3),
            start=str(msg["start"]),
            mean_speed=float(msg["mean_speed"]),
            control_names=tuple(msg["control_names"]),
            measurement_names=tuple(msg["measurement_names"]),
            test_name=str(msg["test_name"]),
            options=dict(msg["options"]),
        )
