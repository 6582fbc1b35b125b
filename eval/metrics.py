"""Pure metrics over estimated trajectories.

Recommended import: ``from eval import metrics``.

* :func:`path_error`: distance from each estimate to the expected-path polyline. The report's
  eq. (5) (``min(|x-10|, |x|, |y+10|, |y|)`` inside the square's bounds, distance to the nearest
  corner outside both) is **not** the distance to the path: outside one bound only (say
  ``x = 12, y = -5``) it returns ``|y|``-type terms of sides the point is nowhere near, and it
  ignores that the sides are segments. We use the exact point-to-polyline distance, which
  equals eq. (5) wherever eq. (5) is right (inside the square, and beyond a corner).
* :func:`running_rmse`: eq. (6), ``RMSE_t = sqrt(mean(error_0..t ^ 2))``.
* :func:`ate`: absolute trajectory error against ground truth (no alignment).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from models.frames import wrap_angle

FloatArray = NDArray[np.float64]


def point_to_polyline(points: FloatArray, polyline: FloatArray) -> FloatArray:
    """Euclidean distance from each of ``(T, 2)`` points to a ``(P, 2)`` polyline: ``(T,)``."""
    p = np.asarray(points, dtype=np.float64)[:, None, :]  # (T, 1, 2)
    a = np.asarray(polyline, dtype=np.float64)[:-1][None]  # (1, S, 2)
    b = np.asarray(polyline, dtype=np.float64)[1:][None]
    ab = b - a
    denom = np.sum(ab * ab, axis=-1)
    denom = np.where(denom > 0, denom, 1.0)
    s = np.clip(np.sum((p - a) * ab, axis=-1) / denom, 0.0, 1.0)
    closest = a + s[..., None] * ab
    return np.asarray(np.min(np.linalg.norm(p - closest, axis=-1), axis=1))


def report_eq5(points: FloatArray, side: float = 10.0) -> FloatArray:
    """The report's eq. (5) with its corner rule, for the clockwise ``side`` m square."""
    p = np.asarray(points, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    inside_x = (x >= 0) & (x <= side)
    inside_y = (y >= -side) & (y <= 0)
    eq5 = np.min(np.abs(np.stack([x - side, x, y + side, y])), axis=0)
    corners = np.array([[0, 0], [side, 0], [side, -side], [0, -side]], dtype=np.float64)
    corner = np.min(np.linalg.norm(p[:, None, :] - corners[None], axis=-1), axis=1)
    return np.asarray(np.where(inside_x | inside_y, eq5, corner))


def path_error(estimates: FloatArray, expected_path: FloatArray) -> FloatArray:
    """Per-step path error (m): distance of each estimate's ``(x, y)`` to the expected path."""
    return point_to_polyline(np.asarray(estimates)[:, :2], expected_path)


def rmse(errors: FloatArray) -> float:
    """Root mean square of the finite entries; NaN if there are none."""
    e = np.asarray(errors, dtype=np.float64)
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e * e))) if e.size else float("nan")


def running_rmse(errors: FloatArray) -> FloatArray:
    """Eq. (6): ``sqrt(cumsum(e^2) / (t + 1))``."""
    e = np.asarray(errors, dtype=np.float64)
    return np.asarray(np.sqrt(np.cumsum(e * e) / np.arange(1, e.size + 1)))


def ate(estimates: FloatArray, truth: FloatArray) -> FloatArray:
    """Per-step position error (m) against ground truth ``(T, >=2)``; NaN where truth is missing."""
    return np.asarray(
        np.linalg.norm(np.asarray(estimates)[:, :2] - np.asarray(truth)[:, :2], axis=1)
    )


def heading_error(estimates_yaw: FloatArray, truth_yaw: FloatArray) -> FloatArray:
    """Per-step wrapped heading error (rad)."""
    return np.asarray(np.abs(wrap_angle(np.asarray(estimates_yaw) - np.asarray(truth_yaw))))


#: Position covariances with an eigenvalue below this (m^2, a 1 µm standard deviation) are a
#: point mass (a PF whose particles all sit on one spot): their NEES is undefined, not huge.
MIN_NEES_VARIANCE = 1e-12


def position_nees(estimates: FloatArray, covs: FloatArray, truth: FloatArray) -> FloatArray:
    """Position NEES ``e^T P^-1 e`` per step over the ``(x, y)`` block; NaN where undefined.

    Undefined: no truth, no covariance, or a (numerically) singular covariance whose smaller
    eigenvalue is below :data:`MIN_NEES_VARIANCE`.
    """
    e = np.asarray(estimates)[:, :2] - np.asarray(truth)[:, :2]
    p = np.asarray(covs)[:, :2, :2]
    out = np.full(e.shape[0], np.nan)
    ok = np.all(np.isfinite(e), axis=1) & np.all(np.isfinite(p), axis=(1, 2))
    if np.any(ok):
        pk = 0.5 * (p[ok] + np.transpose(p[ok], (0, 2, 1)))
        good = np.linalg.eigvalsh(pk)[:, 0] >= MIN_NEES_VARIANCE
        sol = np.linalg.solve(pk[good], e[ok][good][..., None])[..., 0]
        vals = np.full(int(ok.sum()), np.nan)
        vals[good] = np.sum(e[ok][good] * sol, axis=1)
        out[ok] = vals
    return out
