"""A compiled kernel for the user-written ``GaussianSpeedMotion`` (examples/my_models.py).

The compiled particle filter (``estimators.compiled``) asks each model for its kernel:
``motion_kernel()`` returns the model's parameters as a flat ``NamedTuple``; the record's type
is registered with two jitted functions (``prepare``, once per step; ``sample``, over a chunk
of particles). ``CompiledGaussianSpeedMotion`` is the same model with a kernel::

    python -m eval motion._target_=my_kernels.CompiledGaussianSpeedMotion estimator.compiled=true

Conventions (models/kernels/table.py): particles are rows ``P[r, i]`` (x, y, yaw, then cos
and sin of the yaw); ``sample`` moves ``src[:, s0:s0+m]`` into ``dst[:, d0:d0+m]`` and writes
every row, reading its draws from ``Z[k, j]`` (standard normals, ``normals`` rows) in the
order the numpy ``sample`` draws them (here: the speeds, then the yaw noise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
from my_models import GaussianSpeedMotion

from models.base import POSE_SPACE, inherits
from models.kernels import table


class GaussianSpeedRecord(NamedTuple):
    """What the kernel reads: the model's parameters."""

    mean_speed: float
    sigma_speed: float
    sigma_yaw: float


@nb.njit(cache=True)
def gaussian_speed_prepare(rec, ctrl, dt, sv):
    """Once per step: the compass yaw (the control's first entry) and dt."""
    sv[0] = ctrl[0, 0]
    sv[1] = dt


@nb.njit(cache=True)
def gaussian_speed_sample(rec, sv, src, s0, dst, d0, m, U, Z):
    """The numpy ``sample``, one particle at a time: speed ~ N(V, s^2), yaw = compass + noise."""
    for j in range(m):
        speed = rec.mean_speed + rec.sigma_speed * Z[0, j]
        dst[0, d0 + j] = src[0, s0 + j] + speed * src[3, s0 + j] * sv[1]
        dst[1, d0 + j] = src[1, s0 + j] + speed * src[4, s0 + j] * sv[1]
        a = sv[0] + rec.sigma_yaw * Z[1, j]
        yaw = a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))
        dst[2, d0 + j] = yaw
        dst[3, d0 + j] = math.cos(yaw)
        dst[4, d0 + j] = math.sin(yaw)


table.register_motion(
    GaussianSpeedRecord,
    prepare=gaussian_speed_prepare,
    sample=gaussian_speed_sample,
    uniforms=0,
    normals=2,
)


@dataclass(frozen=True, kw_only=True)
class CompiledGaussianSpeedMotion(GaussianSpeedMotion):
    """``GaussianSpeedMotion`` with a compiled kernel."""

    def motion_kernel(self) -> GaussianSpeedRecord | None:
        # No kernel for another state space, or for a subclass that changes the maths.
        if self.state_space != POSE_SPACE or not inherits(self, GaussianSpeedMotion, "sample"):
            return None
        return GaussianSpeedRecord(
            mean_speed=float(self.mean_speed),
            sigma_speed=float(self.sigma_speed),
            sigma_yaw=float(self.sigma_yaw),
        )


__all__ = ["CompiledGaussianSpeedMotion", "GaussianSpeedRecord"]
