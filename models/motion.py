"""Motion models.

Recommended import: ``from models import motion``.

:class:`SeedMotion` is the report's eq. (1)-(2)::

    x_t   = x_{t-1} + V_p cos(yaw_{t-1}) dt
    y_t   = y_{t-1} + V_p sin(yaw_{t-1}) dt
    yaw_t = yaw_p,          V_p ~ U(0, 2 V),  yaw_p = compass_t + N(0, sigma_yaw^2)

with ``V = expected path length / (number of time stamps * dt)`` (eq. 2). No slip: the robot
moves along its previous heading. The control is ``u = [compass_yaw, accel_x, accel_y]``
(accelerations unused).

For the EKF/UKF the same object provides the mean (``V_p = V``), the Jacobian and the process
noise: ``Q = g g^T Var(V_p) + diag(0, 0, sigma_yaw^2)`` with ``g = (cos yaw dt, sin yaw dt, 0)``
and ``Var(V_p) = (2V)^2 / 12``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from models.base import POSE_SPACE, FloatArray, StateSpace
from models.errors import ModelError
from models.frames import wrap_angle

#: Index of the compass yaw in the seed control vector ``[compass_yaw, accel_x, accel_y]``.
CONTROL_YAW = 0


@dataclass(frozen=True, kw_only=True)
class SeedMotion:
    """The report's motion model (eq. 1-2): random speed, compass yaw, no slip.

    Parameters
    ----------
    mean_speed : float
        ``V`` of eq. (2), m/s; speeds are drawn from ``U(0, 2 V)``.
    sigma_yaw : float
        Standard deviation of the compass perturbation, rad.
    """

    mean_speed: float
    sigma_yaw: float = 0.024
    state_space: StateSpace = field(default=POSE_SPACE)

    def __post_init__(self) -> None:
        if not np.isfinite(self.mean_speed) or self.mean_speed < 0:
            raise ModelError(f"motion.mean_speed must be >= 0 m/s, got {self.mean_speed}")
        if not np.isfinite(self.sigma_yaw) or self.sigma_yaw < 0:
            raise ModelError(f"motion.sigma_yaw must be >= 0 rad, got {self.sigma_yaw}")

    def sample(
        self, states: FloatArray, control: FloatArray, dt: float, rng: np.random.Generator
    ) -> FloatArray:
        n = states.shape[0]
        speed = rng.uniform(0.0, 2.0 * self.mean_speed, size=n)
        yaw = states[:, 2]
        out = np.empty_like(states)
        out[:, 0] = states[:, 0] + speed * np.cos(yaw) * dt
        out[:, 1] = states[:, 1] + speed * np.sin(yaw) * dt
        out[:, 2] = wrap_angle(control[CONTROL_YAW] + self.sigma_yaw * rng.standard_normal(n))
        return out

    def mean(self, states: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        yaw = states[:, 2]
        out = np.empty_like(states)
        out[:, 0] = states[:, 0] + self.mean_speed * np.cos(yaw) * dt
        out[:, 1] = states[:, 1] + self.mean_speed * np.sin(yaw) * dt
        out[:, 2] = wrap_angle(np.full(states.shape[0], control[CONTROL_YAW]))
        return out

    def jacobian(self, state: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        yaw = state[2]
        v = self.mean_speed
        return np.array(
            [
                [1.0, 0.0, -v * np.sin(yaw) * dt],
                [0.0, 1.0, v * np.cos(yaw) * dt],
                [0.0, 0.0, 0.0],
            ]
        )

    def noise_cov(self, state: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        yaw = state[2]
        g = np.array([np.cos(yaw) * dt, np.sin(yaw) * dt, 0.0])
        speed_var = (2.0 * self.mean_speed) ** 2 / 12.0
        return np.outer(g, g) * speed_var + np.diag([0.0, 0.0, self.sigma_yaw**2])


def seed_mean_speed(path_length: float, n_steps: int, dt: float) -> float:
    """Eq. (2): ``V = path length / (number of time stamps * dt)``."""
    if n_steps <= 0 or dt <= 0:
        raise ModelError("eq. (2) needs at least one time stamp and dt > 0")
    return float(path_length) / (n_steps * dt)
