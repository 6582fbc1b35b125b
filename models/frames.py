"""Coordinate frames, implemented once.

Recommended import: ``from models import frames``.

Frames (from the lab report, Fig. 1):

* **global**: x east, y north, yaw measured counter-clockwise from +x (0 = facing east);
* **body / IMU**: x forward, y left (right-handed, z up);
* **lidar**: x to the robot's right, y forward.

Lidar to body is a fixed rotation of +90 degrees: ``body = (lidar_y, -lidar_x)``.
Body to global is the rotation by the yaw ``R(yaw) = [[cos, -sin], [sin, cos]]``.
Composed, a lidar point ``(lx, ly)`` is the global offset

    dx = lx sin(yaw) + ly cos(yaw)
    dy = -lx cos(yaw) + ly sin(yaw)

**The report's eq. (3) is wrong for its own frames.** It rotates the lidar reading "clockwise by
theta": ``(lx cos t + ly sin t, -lx sin t + ly cos t)``. At yaw 0 the robot faces east, so a pylon
straight ahead, lidar ``(0, d)``, must lie at global offset ``(d, 0)``; eq. (3) gives ``(0, d)``
(north). Eq. (3) is right only with the angle ``pi/2 - theta`` (which is what the lab's code
did); the composition above is that corrected form.

Compass headings in the lab logs are degrees clockwise from east; :func:`compass_deg_to_yaw`
converts them to the global convention.

All functions are vectorised: ``yaw`` may be a scalar or an ``(N,)`` array, and points are
``(..., 2)`` arrays whose leading axes broadcast against ``yaw``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from models.angles import wrap
from models.arrays import FloatArray

#: Wrap angles to ``[-pi, pi)`` (:func:`models.angles.wrap`, kept here beside the frames).
wrap_angle = wrap


def rotation(yaw: ArrayLike) -> FloatArray:
    """Rotation matrices ``R(yaw)`` of shape ``(..., 2, 2)`` (counter-clockwise by ``yaw``)."""
    y = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(y), np.sin(y)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


def lidar_to_body(points: ArrayLike) -> FloatArray:
    """Lidar frame (x right, y forward) to body frame (x forward, y left)."""
    p = np.asarray(points, dtype=np.float64)
    return np.stack([p[..., 1], -p[..., 0]], axis=-1)


def body_to_lidar(points: ArrayLike) -> FloatArray:
    """Body frame (x forward, y left) to lidar frame (x right, y forward)."""
    p = np.asarray(points, dtype=np.float64)
    return np.stack([-p[..., 1], p[..., 0]], axis=-1)


def body_to_global(points: ArrayLike, yaw: ArrayLike) -> FloatArray:
    """Rotate body-frame vectors into the global frame (no translation)."""
    p = np.asarray(points, dtype=np.float64)
    y = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(y), np.sin(y)
    return np.stack([c * p[..., 0] - s * p[..., 1], s * p[..., 0] + c * p[..., 1]], axis=-1)


def global_to_body(points: ArrayLike, yaw: ArrayLike) -> FloatArray:
    """Rotate global-frame vectors into the body frame (inverse of :func:`body_to_global`)."""
    p = np.asarray(points, dtype=np.float64)
    y = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(y), np.sin(y)
    return np.stack([c * p[..., 0] + s * p[..., 1], -s * p[..., 0] + c * p[..., 1]], axis=-1)


def lidar_to_global(points: ArrayLike, yaw: ArrayLike) -> FloatArray:
    """Lidar-frame vectors to global-frame offsets: ``R(yaw) @ lidar_to_body(points)``."""
    p = np.asarray(points, dtype=np.float64)
    y = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(y), np.sin(y)
    lx, ly = p[..., 0], p[..., 1]
    return np.stack([lx * s + ly * c, -lx * c + ly * s], axis=-1)


def global_to_lidar(points: ArrayLike, yaw: ArrayLike) -> FloatArray:
    """Global-frame offsets to lidar-frame vectors (inverse of :func:`lidar_to_global`)."""
    return body_to_lidar(global_to_body(points, yaw))


def report_eq3(points: ArrayLike, yaw: ArrayLike) -> FloatArray:
    """The report's eq. (3) exactly as printed (kept to document and test the discrepancy)."""
    p = np.asarray(points, dtype=np.float64)
    y = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(y), np.sin(y)
    lx, ly = p[..., 0], p[..., 1]
    return np.stack([lx * c + ly * s, -lx * s + ly * c], axis=-1)


def compass_deg_to_yaw(heading_deg: ArrayLike) -> FloatArray:
    """Compass heading (degrees, clockwise, 0 = east in the lab logs) to global yaw (rad, CCW)."""
    return wrap_angle(-np.deg2rad(np.asarray(heading_deg, dtype=np.float64)))
