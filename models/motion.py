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
from typing import ClassVar

import numpy as np

from models.base import POSE_SPACE, FloatArray, StateSpace, inherits
from models.errors import ModelError
from models.frames import wrap_angle
from models.kernels.records import ImuAccelRecord, SeedMotionRecord, SpeedStateRecord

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

    #: The sensor suite (``Episode.kind``) this model is written for.
    episode_kind: ClassVar[str] = "pylon"

    mean_speed: float
    sigma_yaw: float = 0.024
    state_space: StateSpace = field(default=POSE_SPACE)

    def __post_init__(self) -> None:
        if not np.isfinite(self.mean_speed) or self.mean_speed < 0:
            raise ModelError(f"motion.mean_speed must be >= 0 m/s, got {self.mean_speed}")
        if not np.isfinite(self.sigma_yaw) or self.sigma_yaw < 0:
            raise ModelError(f"motion.sigma_yaw must be >= 0 rad, got {self.sigma_yaw}")

    def motion_kernel(self) -> SeedMotionRecord | None:
        """The compiled kernel's record (:mod:`models.kernels.seed`); ``None`` for another
        state space or a subclass that changes :meth:`sample`."""
        if self.state_space != POSE_SPACE or not inherits(self, SeedMotion, "sample"):
            return None
        return SeedMotionRecord(vmax=2.0 * float(self.mean_speed), sigma_yaw=float(self.sigma_yaw))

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


#: State of :class:`SpeedStateMotion`: the pose and the forward speed.
SPEED_STATE_SPACE = StateSpace(names=("x", "y", "yaw", "v"), angle_indices=(2,), extra_var=0.25)


@dataclass(frozen=True, kw_only=True)
class SpeedStateMotion:
    """Speed in the state: a speed random walk, the position moved along the compass yaw.

    State ``[x, y, yaw, v]``; control ``u = [compass_yaw, accel_x, accel_y]`` (accelerations
    unused). With ``c = u[0]`` the compass yaw of this step::

        x_t   = x + v cos(c) dt + w_x,      w_x, w_y ~ N(0, sigma_pos^2 dt)
        y_t   = y + v sin(c) dt + w_y,
        yaw_t = c + w_yaw,                  w_yaw ~ N(0, sigma_yaw^2)
        v_t   = v + w_v,                    w_v ~ N(0, sigma_speed^2 dt)

    Unlike the seed's model the speed is *estimated* (it persists from step to step and the
    measurements correct it) instead of drawn afresh from ``U(0, 2V)``; yaw is the compass
    reading, refined by the measurement update (a lidar-frame measurement observes it).

    Parameters
    ----------
    sigma_speed : float
        Speed random-walk density, m/s per sqrt(s).
    sigma_yaw : float
        Compass noise, rad.
    sigma_pos : float
        Position diffusion (slip, wander), m per sqrt(s).
    """

    #: The sensor suite (``Episode.kind``) this model is written for.
    episode_kind: ClassVar[str] = "pylon"

    sigma_speed: float = 0.5
    sigma_yaw: float = 0.024
    sigma_pos: float = 0.01
    state_space: StateSpace = field(default=SPEED_STATE_SPACE)

    def __post_init__(self) -> None:
        for name in ("sigma_speed", "sigma_yaw", "sigma_pos"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ModelError(f"motion.{name} must be >= 0, got {value}")

    def motion_kernel(self) -> SpeedStateRecord | None:
        """The compiled kernel's record (:mod:`models.kernels.speed`); ``None`` for another
        state space or a subclass that changes :meth:`sample` or :meth:`mean`."""
        if self.state_space != SPEED_STATE_SPACE or not inherits(
            self, SpeedStateMotion, "sample", "mean"
        ):
            return None
        return SpeedStateRecord(
            sigma_speed=float(self.sigma_speed),
            sigma_yaw=float(self.sigma_yaw),
            sigma_pos=float(self.sigma_pos),
        )

    def sample(
        self, states: FloatArray, control: FloatArray, dt: float, rng: np.random.Generator
    ) -> FloatArray:
        n = states.shape[0]
        out = self.mean(states, control, dt)
        sd = np.sqrt(max(dt, 0.0))
        out[:, :2] += self.sigma_pos * sd * rng.standard_normal((n, 2))
        out[:, 2] = wrap_angle(out[:, 2] + self.sigma_yaw * rng.standard_normal(n))
        out[:, 3] += self.sigma_speed * sd * rng.standard_normal(n)
        return out

    def mean(self, states: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        c = float(control[CONTROL_YAW])
        out = np.array(states, dtype=np.float64)
        out[:, 0] += states[:, 3] * np.cos(c) * dt
        out[:, 1] += states[:, 3] * np.sin(c) * dt
        out[:, 2] = wrap_angle(c)
        return out

    def jacobian(self, state: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        c = float(control[CONTROL_YAW])
        return np.array(
            [
                [1.0, 0.0, 0.0, np.cos(c) * dt],
                [0.0, 1.0, 0.0, np.sin(c) * dt],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )

    def noise_cov(self, state: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        d = max(dt, 0.0)
        return np.diag(
            [
                self.sigma_pos**2 * d,
                self.sigma_pos**2 * d,
                self.sigma_yaw**2,
                self.sigma_speed**2 * d,
            ]
        )


#: State of :class:`ImuAccelMotion` (the Lab 3 EKF's), global frame.
IMU_STATE_SPACE = StateSpace(
    names=("x_dot", "x", "y_dot", "y", "theta_dot", "theta", "theta_prev"),
    angle_indices=(5, 6),
    pose_indices=(1, 3, 5),
    extra_var=1.0,
)


@dataclass(frozen=True, kw_only=True)
class ImuAccelMotion:
    """The Lab 3 EKF's motion model: IMU accelerations rotated by the compass yaw, integrated.

    State ``[x_dot, x, y_dot, y, theta_dot, theta, theta_prev]`` (global frame); the lab's
    control is ``u = [a_x, a_y, yaw]`` (body-frame accelerations, x forward and y left, and the
    compass yaw), read from the seed control vector ``[compass_yaw, accel_x, accel_y]``. With
    ``c, s = cos(yaw), sin(yaw)``::

        x_dot' = x_dot + (a_x c - a_y s) dt        x' = x + x_dot dt
        y_dot' = y_dot + (a_x s + a_y c) dt        y' = y + y_dot dt
        theta_dot' = (theta - theta_prev) / dt     theta' = yaw      theta_prev' = theta

    The compass is a control input, not a measurement. The process noise is the control noise
    mapped through the control Jacobian, ``Q = G_u R G_u^T`` with
    ``R = diag(accel_var_x, accel_var_y, yaw_var)`` (the lab's measured variances
    1.8373, 1.1991 (m/s^2)^2 and 5.8709e-4 rad^2); ``G_x`` is :meth:`jacobian`. The PF samples
    the same model by perturbing the control with ``N(0, R)``.

    Two deliberate departures from the lab's code, neither of which changes x, y or theta:
    ``theta - theta_prev`` is wrapped before dividing by dt, and a step with ``dt <= 0`` (the
    first step of a log) keeps ``theta_dot``. ``fixed_dt`` replaces the log's time steps by a
    constant (the lab used 0.1 s throughout; null = the episode's own ``dt``).
    """

    #: The sensor suite (``Episode.kind``) this model is written for.
    episode_kind: ClassVar[str] = "pylon"

    accel_var: tuple[float, float] = (1.8373, 1.1991)
    yaw_var: float = 5.8709e-4
    fixed_dt: float | None = None
    state_space: StateSpace = field(default=IMU_STATE_SPACE)

    def __post_init__(self) -> None:
        if len(self.accel_var) != 2 or not all(np.isfinite(v) and v >= 0 for v in self.accel_var):
            raise ModelError(f"motion.accel_var must be two variances >= 0, got {self.accel_var}")
        if not np.isfinite(self.yaw_var) or self.yaw_var < 0:
            raise ModelError(f"motion.yaw_var must be >= 0 rad^2, got {self.yaw_var}")
        if self.fixed_dt is not None and not (np.isfinite(self.fixed_dt) and self.fixed_dt > 0):
            raise ModelError(f"motion.fixed_dt must be > 0 s or null, got {self.fixed_dt}")

    @property
    def control_cov(self) -> FloatArray:
        """``R``, the covariance of the lab's control ``[a_x, a_y, yaw]``."""
        return np.diag([self.accel_var[0], self.accel_var[1], self.yaw_var])

    def _dt(self, dt: float) -> float:
        return float(self.fixed_dt) if self.fixed_dt is not None and dt > 0 else float(dt)

    @staticmethod
    def lab_control(control: FloatArray) -> FloatArray:
        """The lab's ``[a_x, a_y, yaw]`` from the seed control ``[compass_yaw, a_x, a_y]``."""
        c = np.asarray(control, dtype=np.float64)
        return np.array([c[1], c[2], c[CONTROL_YAW]])

    def _propagate(
        self, states: FloatArray, ax: FloatArray, ay: FloatArray, yaw: FloatArray, dt: float
    ) -> FloatArray:
        s = np.asarray(states, dtype=np.float64)
        c, sn = np.cos(yaw), np.sin(yaw)
        out = np.empty_like(s)
        out[:, 0] = s[:, 0] + (ax * c - ay * sn) * dt
        out[:, 1] = s[:, 1] + s[:, 0] * dt
        out[:, 2] = s[:, 2] + (ax * sn + ay * c) * dt
        out[:, 3] = s[:, 3] + s[:, 2] * dt
        if dt > 0:
            out[:, 4] = wrap_angle(s[:, 5] - s[:, 6]) / dt
        else:
            out[:, 4] = s[:, 4]
        out[:, 5] = wrap_angle(yaw)
        out[:, 6] = s[:, 5]
        return out

    def mean(self, states: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        ax, ay, yaw = self.lab_control(control)
        n = np.asarray(states).shape[0]
        return self._propagate(
            states, np.full(n, ax), np.full(n, ay), np.full(n, yaw), self._dt(dt)
        )

    def motion_kernel(self) -> ImuAccelRecord | None:
        """The compiled kernel's record (:mod:`models.kernels.speed`); ``None`` for another
        state space or a subclass that changes :meth:`sample`."""
        if self.state_space != IMU_STATE_SPACE or not inherits(
            self, ImuAccelMotion, "sample", "_propagate", "_dt", "lab_control"
        ):
            return None
        return ImuAccelRecord(
            sd_ax=float(np.sqrt(self.accel_var[0])),
            sd_ay=float(np.sqrt(self.accel_var[1])),
            sd_yaw=float(np.sqrt(self.yaw_var)),
            fixed_dt=0.0 if self.fixed_dt is None else float(self.fixed_dt),
        )

    def sample(
        self, states: FloatArray, control: FloatArray, dt: float, rng: np.random.Generator
    ) -> FloatArray:
        n = np.asarray(states).shape[0]
        u = self.lab_control(control)[None, :] + rng.standard_normal((n, 3)) * np.sqrt(
            np.diag(self.control_cov)
        )
        return self._propagate(states, u[:, 0], u[:, 1], u[:, 2], self._dt(dt))

    def jacobian(self, state: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        """``G_x``: the lab's Jacobian with respect to the state."""
        h = self._dt(dt)
        g = np.zeros((7, 7))
        g[0, 0] = g[2, 2] = 1.0
        g[1, 0] = g[3, 2] = h
        g[1, 1] = g[3, 3] = 1.0
        if h > 0:
            g[4, 5], g[4, 6] = 1.0 / h, -1.0 / h
        else:
            g[4, 4] = 1.0
        g[6, 5] = 1.0
        return g

    def control_jacobian(self, state: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        """``G_u``: the Jacobian with respect to the lab's control ``[a_x, a_y, yaw]``."""
        h = self._dt(dt)
        ax, ay, yaw = self.lab_control(control)
        c, s = np.cos(yaw), np.sin(yaw)
        g = np.zeros((7, 3))
        g[0] = [h * c, -h * s, (-ax * s - ay * c) * h]
        g[2] = [h * s, h * c, (ax * c - ay * s) * h]
        g[5, 2] = 1.0
        return g

    def noise_cov(self, state: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        """``Q = G_u R G_u^T``."""
        gu = self.control_jacobian(state, control, dt)
        return np.asarray(gu @ self.control_cov @ gu.T)
