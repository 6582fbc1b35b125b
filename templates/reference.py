"""Reference solution of the particle-filter lab: it scores full marks on the default rubric.

(Instructors: do not hand this file to students.) Three changes to the starter's plain PF:

1. **Speed in the state.** The report's motion model draws a fresh speed ``U(0, 2V)`` for every
   particle at every step, which forgets that a robot's speed changes smoothly. Here the state
   is ``[x, y, yaw, v]``; ``v`` follows a random walk (``accel_sigma`` m/s per sqrt(s)),
   clipped to ``[0, 3V]``, and the lidar updates select the particles whose speed explains the
   motion. This is what cuts the error by half or more.
2. **Weighted-mean extraction** instead of the single heaviest particle, and **systematic
   resampling** (lower variance than multinomial).
3. **A measurement noise that matches the sensor chain**: the lidar offset is rotated with a
   compass yaw that is off by about 0.024 rad, so at 5-7 m from the pylon the global offset
   is off by ~0.15 m, not by the lidar's 7.5 mm: sigma = 0.2 m.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from estimators.base import Estimator, Prior
from estimators.extraction import mean
from estimators.particle_filter import ParticleFilter
from estimators.resampling import systematic
from eval.grading.context import SubmissionContext
from models.base import FloatArray, StateSpace
from models.frames import wrap_angle
from models.measurement import SeedPylonMeasurement

SPEED_SPACE = StateSpace(names=("x", "y", "yaw", "v"), angle_indices=(2,), extra_var=0.1)


@dataclass(frozen=True, kw_only=True)
class SpeedWalkMotion:
    """Pose plus speed: ``v`` random walk, position moves along the previous yaw (eq. 1),
    yaw from the compass plus ``N(0, sigma_yaw^2)``."""

    v_max: float
    accel_sigma: float = 1.0
    sigma_yaw: float = 0.024
    state_space: StateSpace = field(default=SPEED_SPACE)

    def sample(
        self, states: FloatArray, control: FloatArray, dt: float, rng: np.random.Generator
    ) -> FloatArray:
        n = states.shape[0]
        out = states.copy()
        noise = self.accel_sigma * np.sqrt(max(dt, 0.0)) * rng.standard_normal(n)
        v = np.clip(states[:, 3] + noise, 0.0, self.v_max)
        yaw = states[:, 2]
        out[:, 0] += v * np.cos(yaw) * dt
        out[:, 1] += v * np.sin(yaw) * dt
        out[:, 2] = wrap_angle(control[0] + self.sigma_yaw * rng.standard_normal(n))
        out[:, 3] = v
        return out


class SpeedPF(ParticleFilter):
    """The project's PF, with each particle's initial speed drawn from ``U(0, v_max)``."""

    def reset(self, prior: Prior, rng: np.random.Generator) -> None:
        super().reset(prior, rng)
        v_max = self.motion.v_max  # type: ignore[attr-defined]
        self._particles[:, 3] = rng.uniform(0.0, v_max, self.num_particles)


def make_estimator(context: SubmissionContext) -> Estimator:
    motion = SpeedWalkMotion(v_max=3.0 * context.mean_speed, accel_sigma=1.0, sigma_yaw=0.024)
    landmark = (float(context.landmarks[0, 0]), float(context.landmarks[0, 1]))
    measurement = SeedPylonMeasurement(landmark=landmark, sigma=0.2, state_space=SPEED_SPACE)
    return SpeedPF(
        motion=motion,
        measurement=measurement,
        num_particles=context.particles,
        resampler=systematic,
        extractor=mean,
    )
