"""A user-written motion model, plugged into pfcompare without editing it.

``GaussianSpeedMotion`` replaces eq. (2)'s uniform speed ``U(0, 2V)`` by a Gaussian speed
``N(V, sigma_speed^2)`` around the same mean ``V``: most of the seed model's particles move far
slower or faster than the robot does. It implements the motion-model interface
(``models.base.MotionModel``): ``sample`` for the particle filter; ``mean``, ``jacobian`` and
``noise_cov`` for the Kalman filters. Run it with::

    python -m eval motion._target_=my_models.GaussianSpeedMotion motion.sigma_speed=0.1
    python -m eval --config-dir configs motion=gaussian_speed        # configs/motion/*.yaml
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from models.base import POSE_SPACE, FloatArray, StateSpace
from models.frames import wrap_angle


@dataclass(frozen=True, kw_only=True)
class GaussianSpeedMotion:
    """Speed ``N(mean_speed, sigma_speed^2)`` along the compass yaw plus ``N(0, sigma_yaw^2)``.

    ``mean_speed`` left unset (``null`` in the config) is supplied by the run: eq. (2) from the
    dataset, as for the seed model.
    """

    #: The sensor suite this model reads: the seed's control ``[compass_yaw, accel_x, accel_y]``.
    episode_kind = "pylon"

    mean_speed: float
    sigma_speed: float = 0.1
    sigma_yaw: float = 0.024
    state_space: StateSpace = field(default=POSE_SPACE)

    def __post_init__(self) -> None:
        if not self.sigma_speed >= 0 or not self.sigma_yaw >= 0:
            raise ValueError(f"sigmas must be >= 0, got {self.sigma_speed}, {self.sigma_yaw}")

    def sample(
        self, states: FloatArray, control: FloatArray, dt: float, rng: np.random.Generator
    ) -> FloatArray:
        n = states.shape[0]
        speed = self.mean_speed + self.sigma_speed * rng.standard_normal(n)
        out = np.empty_like(states)
        out[:, 0] = states[:, 0] + speed * np.cos(states[:, 2]) * dt
        out[:, 1] = states[:, 1] + speed * np.sin(states[:, 2]) * dt
        out[:, 2] = wrap_angle(control[0] + self.sigma_yaw * rng.standard_normal(n))
        return out

    def mean(self, states: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        out = np.empty_like(states)
        out[:, 0] = states[:, 0] + self.mean_speed * np.cos(states[:, 2]) * dt
        out[:, 1] = states[:, 1] + self.mean_speed * np.sin(states[:, 2]) * dt
        out[:, 2] = wrap_angle(np.full(states.shape[0], control[0]))
        return out

    def jacobian(self, state: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        v, yaw = self.mean_speed, state[2]
        return np.array(
            [[1.0, 0.0, -v * np.sin(yaw) * dt], [0.0, 1.0, v * np.cos(yaw) * dt], [0, 0, 0.0]]
        )

    def noise_cov(self, state: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        g = np.array([np.cos(state[2]) * dt, np.sin(state[2]) * dt, 0.0])
        return np.outer(g, g) * self.sigma_speed**2 + np.diag([0.0, 0.0, self.sigma_yaw**2])
