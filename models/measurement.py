"""Measurement models.

Recommended import: ``from models import measurement``.

:class:`SeedPylonMeasurement` is the report's eq. (3)-(4): the lidar reading of the pylon is
rotated into the global frame with the state's yaw (eq. 3 *corrected*, see :mod:`models.frames`)
and compared with ``landmark - position`` (eq. 4)::

    z = lidar_to_global(lidar, yaw) ,    h(x) = (X_L - x, Y_L - y)

with a Gaussian likelihood of standard deviation ``sigma`` per axis. The Jacobian used by the
EKF/UKF is that of ``h`` alone (``H = [[-1, 0, 0], [0, -1, 0]]``): as in the lab's Lab 3 EKF,
the reading is rotated with the *predicted* yaw and then treated as given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from models.base import (
    POSE_SPACE,
    FloatArray,
    GaussianMeasurementModel,
    StateSpace,
    inherits,
)
from models.errors import ModelError
from models.frames import global_to_lidar, lidar_to_global
from models.kernels.records import MeasurementKernel, PylonRecord


def _check_pylon(landmark: tuple[float, float], sigma: float) -> None:
    """The parameter checks shared by the two pylon models."""
    if not np.isfinite(sigma) or sigma <= 0:
        raise ModelError(f"measurement.sigma must be > 0 m, got {sigma}")
    if len(landmark) != 2:
        raise ModelError(f"measurement.landmark must be [x, y], got {landmark}")


@dataclass(frozen=True, kw_only=True)
class SeedPylonMeasurement(GaussianMeasurementModel):
    """Eq. (3)-(4): global-frame offset to one known landmark.

    Parameters
    ----------
    landmark : (2,) array
        Pylon position in the global frame, m.
    sigma : float
        Likelihood standard deviation per global axis, m.
    state_space : StateSpace
        Where the filter's state keeps x, y and yaw.
    """

    #: The sensor suite (``Episode.kind``) this model is written for.
    episode_kind: ClassVar[str] = "pylon"

    landmark: tuple[float, float] = (5.0, -5.0)
    sigma: float = 0.1
    state_space: StateSpace = POSE_SPACE
    dim: int = 2
    angle_indices: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        _check_pylon(self.landmark, self.sigma)

    def observed(self, row: FloatArray, states: FloatArray) -> FloatArray:
        yaw = states[:, self.state_space.pose_indices[2]]
        return lidar_to_global(np.asarray(row[:2])[None, :], yaw)

    def predict(self, states: FloatArray, row: FloatArray) -> FloatArray:
        ix, iy, _ = self.state_space.pose_indices
        return np.stack(
            [self.landmark[0] - states[:, ix], self.landmark[1] - states[:, iy]], axis=-1
        )

    def jacobian(self, state: FloatArray, row: FloatArray) -> FloatArray:
        ix, iy, _ = self.state_space.pose_indices
        h = np.zeros((2, self.state_space.dim))
        h[0, ix] = -1.0
        h[1, iy] = -1.0
        return h

    def noise_cov(self, row: FloatArray) -> FloatArray:
        return np.eye(2) * self.sigma**2

    def invert(self, rows: FloatArray, states: FloatArray, rng: np.random.Generator) -> FloatArray:
        """States consistent with a pylon reading: ``states`` with their positions replaced by
        ``landmark - lidar_to_global(reading, yaw) + N(0, sigma^2 I)``, given each state's own
        yaw (one of the ``(K, 2)`` rows, chosen at random per state; other dimensions kept)."""
        return _invert_pylon(self, rows, states, rng, global_noise=True)

    def measurement_kernel(self) -> MeasurementKernel | None:
        """The compiled kernel's records (:mod:`models.kernels.seed`)."""
        return _pylon_kernel(self, SeedPylonMeasurement, lidar_frame=0)

    def log_likelihood(self, rows: FloatArray, states: FloatArray) -> FloatArray:
        # Closed form of the Gaussian for the isotropic case: faster than the generic mixin.
        states = np.asarray(states, dtype=np.float64)
        total = np.zeros(states.shape[0])
        norm = -np.log(2.0 * np.pi * self.sigma**2)
        for row in np.atleast_2d(np.asarray(rows, dtype=np.float64)):
            r = self.observed(row, states) - self.predict(states, row)
            total += norm - 0.5 * np.sum(r * r, axis=1) / self.sigma**2
        return total


@dataclass(frozen=True, kw_only=True)
class LidarFrameMeasurement(GaussianMeasurementModel):
    """The lidar reading predicted in the lidar frame from the state's pose.

    Instead of rotating the reading into the global frame with a (noisy) yaw and treating the
    result as data (the seed's eq. 3), this model predicts what the lidar should read::

        z = lidar reading (x right, y forward),    h(x) = global_to_lidar(landmark - p, yaw)

    with ``p = (x, y)`` and ``yaw`` read through ``state_space.pose_indices``, so the lidar
    informs the yaw as well as the position; Gaussian noise of ``sigma`` per lidar axis.
    Writing ``d = landmark - p``, ``c, s = cos(yaw), sin(yaw)``::

        h = (s d_x - c d_y,  c d_x + s d_y)

    Parameters
    ----------
    landmark : (2,) array
        Pylon position in the global frame, m.
    sigma : float
        Standard deviation per lidar axis, m (the lab's lidar: 0.0075 m; a larger value
        absorbs model error).
    state_space : StateSpace
        Where the filter's state keeps x, y and yaw.
    """

    #: The sensor suite (``Episode.kind``) this model is written for.
    episode_kind: ClassVar[str] = "pylon"

    landmark: tuple[float, float] = (5.0, -5.0)
    sigma: float = 0.02
    state_space: StateSpace = POSE_SPACE
    dim: int = 2
    angle_indices: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        _check_pylon(self.landmark, self.sigma)

    def observed(self, row: FloatArray, states: FloatArray) -> FloatArray:
        return np.broadcast_to(np.asarray(row, dtype=np.float64)[:2], (len(states), 2))

    def predict(self, states: FloatArray, row: FloatArray) -> FloatArray:
        ix, iy, iyaw = self.state_space.pose_indices
        s = np.asarray(states, dtype=np.float64)
        offset = np.stack([self.landmark[0] - s[:, ix], self.landmark[1] - s[:, iy]], axis=-1)
        return global_to_lidar(offset, s[:, iyaw])

    def jacobian(self, state: FloatArray, row: FloatArray) -> FloatArray:
        ix, iy, iyaw = self.state_space.pose_indices
        dx, dy = self.landmark[0] - state[ix], self.landmark[1] - state[iy]
        c, s = np.cos(state[iyaw]), np.sin(state[iyaw])
        h = np.zeros((2, self.state_space.dim))
        h[0, ix], h[0, iy], h[0, iyaw] = -s, c, c * dx + s * dy
        h[1, ix], h[1, iy], h[1, iyaw] = -c, -s, -s * dx + c * dy
        return h

    def noise_cov(self, row: FloatArray) -> FloatArray:
        return np.eye(2) * self.sigma**2

    def invert(self, rows: FloatArray, states: FloatArray, rng: np.random.Generator) -> FloatArray:
        """States consistent with a lidar reading: ``states`` with their positions replaced by
        ``landmark - lidar_to_global(reading + N(0, sigma^2 I), yaw)``, given each state's own
        yaw (one of the ``(K, 2)`` rows, chosen at random per state; other dimensions kept)."""
        return _invert_pylon(self, rows, states, rng, global_noise=False)

    def measurement_kernel(self) -> MeasurementKernel | None:
        """The compiled kernel's records (:mod:`models.kernels.seed`)."""
        return _pylon_kernel(self, LidarFrameMeasurement, lidar_frame=1)

    def log_likelihood(self, rows: FloatArray, states: FloatArray) -> FloatArray:
        # Isotropic Gaussian in closed form (equal to the generic mixin, tested).
        states = np.asarray(states, dtype=np.float64)
        total = np.zeros(states.shape[0])
        norm = -np.log(2.0 * np.pi * self.sigma**2)
        for row in np.atleast_2d(np.asarray(rows, dtype=np.float64)):
            r = np.asarray(row[:2])[None, :] - self.predict(states, row)
            total += norm - 0.5 * np.sum(r * r, axis=1) / self.sigma**2
        return total


def _pylon_kernel(
    model: SeedPylonMeasurement | LidarFrameMeasurement, owner: type, lidar_frame: int
) -> MeasurementKernel | None:
    """The compiled kernel of a pylon model (:mod:`models.kernels.seed`), unless a subclass
    changed its likelihood."""
    if not inherits(model, owner, "log_likelihood", "observed", "predict"):
        return None
    ss = model.state_space
    ix, iy, _ = ss.pose_indices
    sigma = float(model.sigma)
    record = PylonRecord(
        lm_x=float(model.landmark[0]),
        lm_y=float(model.landmark[1]),
        sigma=sigma,
        lidar_frame=lidar_frame,
        ix=int(ix),
        iy=int(iy),
        icos=ss.dim,
        isin=ss.dim + 1,
        log_norm=-math.log(2.0 * math.pi) - 2.0 * math.log(sigma),
    )
    return MeasurementKernel(model=record)


def _invert_pylon(
    model: SeedPylonMeasurement | LidarFrameMeasurement,
    rows: FloatArray,
    states: FloatArray,
    rng: np.random.Generator,
    *,
    global_noise: bool,
) -> FloatArray:
    """Shared inversion of the two pylon models (noise in the global or the lidar frame)."""
    out = np.array(states, dtype=np.float64)
    z = np.atleast_2d(np.asarray(rows, dtype=np.float64))[:, :2]
    if z.shape[0] == 0 or out.shape[0] == 0:
        return out
    n = out.shape[0]
    ix, iy, iyaw = model.state_space.pose_indices
    reading = z[rng.integers(0, z.shape[0], size=n)] if z.shape[0] > 1 else np.repeat(z, n, 0)
    noise = model.sigma * rng.standard_normal((n, 2))
    if not global_noise:
        reading = reading + noise
    offset = lidar_to_global(reading, out[:, iyaw])
    if global_noise:
        offset = offset + noise
    out[:, ix] = model.landmark[0] - offset[:, 0]
    out[:, iy] = model.landmark[1] - offset[:, 1]
    return out
