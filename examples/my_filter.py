"""A user-written estimator: a submission with ``make_estimator(context)`` (the grading
interface of ``templates/starter.py``), run beside the built-in filters::

    python -m eval estimator=submission estimator.path=my_filter.py
    python -m eval --config-dir configs estimator=my_filter            # configs/estimator/*.yaml

``LidarFixFilter`` is not a particle filter: it dead-reckons with eq. (2)'s mean speed along the
compass yaw and, whenever the lidar sees the pylon, blends towards the position the lidar
implies (``landmark - R(yaw) z``) with a fixed gain: a complementary filter in a dozen lines.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from estimators.base import Prior, Snapshot, StepOutput
from eval.grading.context import SubmissionContext
from models.base import POSE_SPACE, StateSpace
from models.frames import lidar_to_global, wrap_angle


class LidarFixFilter:
    """Dead reckoning corrected towards each lidar fix by ``gain`` (0: never, 1: jump)."""

    def __init__(self, landmark: np.ndarray, speed: float, gain: float = 0.3) -> None:
        self.landmark = np.asarray(landmark, dtype=np.float64)
        self.speed = float(speed)
        self.gain = float(gain)
        self.pose = np.zeros(3)

    @property
    def state_space(self) -> StateSpace:
        return POSE_SPACE

    def reset(self, prior: Prior, rng: np.random.Generator) -> None:
        self.pose = prior.mean_cov()[0].copy()

    def step(self, dt: float, control: Any, measurement: Any) -> StepOutput:
        yaw = float(control[0])
        x, y = self.pose[0], self.pose[1]
        self.pose = np.array(
            [x + self.speed * np.cos(yaw) * dt, y + self.speed * np.sin(yaw) * dt, yaw]
        )
        rows = np.asarray(measurement, dtype=np.float64).reshape(-1, 2)
        for row in rows:
            fix = self.landmark - lidar_to_global(row[None, :], np.array([yaw]))[0]
            self.pose[:2] += self.gain * (fix - self.pose[:2])
        self.pose[2] = wrap_angle(self.pose[2])
        return StepOutput(mean=self.pose.copy(), updated=len(rows) > 0)

    def snapshot(self) -> Snapshot:
        return Snapshot(mean=self.pose.copy(), cov=np.diag([0.05, 0.05, 0.01]))


def make_estimator(context: SubmissionContext) -> LidarFixFilter:
    gain = float(context.options.get("gain", 0.3))
    return LidarFixFilter(context.landmarks[0], context.mean_speed, gain)
