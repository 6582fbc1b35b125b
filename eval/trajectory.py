"""Trajectory metrics and files: relative pose error, SE(2) alignment, TUM trajectory files.

Recommended import: ``from eval import trajectory``.

* :func:`rpe`: relative pose error over fixed windows (a distance travelled along the truth,
  or a time span). For a pair of steps ``(i, j)`` with relative motions
  ``Δ_est = T_est,i⁻¹ T_est,j`` and ``Δ_gt = T_gt,i⁻¹ T_gt,j`` (``T`` a pose in SE(2)), the
  error ``E = Δ_gt⁻¹ Δ_est`` has translation ``‖R(θ_est,i)ᵀ(p_est,j − p_est,i) −
  R(θ_gt,i)ᵀ(p_gt,j − p_gt,i)‖`` and rotation ``|wrap((θ_est,j − θ_est,i) − (θ_gt,j −
  θ_gt,i))|``. Every step starts a window (all pairs, as the TUM benchmark's RPE); the window
  of step ``i`` ends at the first ``j`` whose truth path length (or time) from ``i`` reaches
  the window. Unlike the ATE, the RPE does not accumulate a past error: it measures drift per
  metre or per second.
* :func:`umeyama_se2`: the rotation and translation (no scale) that best map the estimate onto
  the truth in least squares (Umeyama 1991, restricted to the plane). Off by default: in
  map-frame localisation the estimate and the truth share a frame, and aligning would hide a
  real error.
* :func:`write_tum`: the TUM RGB-D trajectory format, one line ``t tx ty tz qx qy qz qw`` per
  pose (``tz = 0``; the yaw as the unit quaternion ``(0, 0, sin(θ/2), cos(θ/2))``), which evo
  (``evo_traj tum``, ``evo_ape tum``, ``evo_rpe tum``) and the TUM benchmark scripts read as
  they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from datasets.atomic import atomic_write_text
from models.angles import wrap
from models.arrays import FloatArray
from models.frames import rotation

#: Header line of the TUM files (evo and the TUM tools skip lines starting with ``#``).
TUM_HEADER = "# timestamp tx ty tz qx qy qz qw"


def window_ends(t: FloatArray, truth_xy: FloatArray, delta: float, unit: str) -> NDArray[np.int64]:
    """For every step ``i``, the first step ``j > i`` whose truth path length from ``i``
    (``unit="m"``) or time from ``i`` (``unit="s"``) is at least ``delta``; ``-1`` if none.

    Path length skips steps without truth (a missing stretch adds the straight line between
    the poses on either side of it)."""
    if not delta > 0:
        raise ValueError(f"RPE window must be > 0, got {delta}")
    n = len(t)
    if unit == "s":
        along = np.asarray(t, dtype=np.float64)
    elif unit == "m":
        xy = np.asarray(truth_xy, dtype=np.float64)[:, :2]
        ok = np.all(np.isfinite(xy), axis=1)
        along = np.full(n, np.nan)
        idx = np.flatnonzero(ok)
        if idx.size:
            seg = np.linalg.norm(np.diff(xy[idx], axis=0), axis=1)
            along[idx] = np.concatenate([[0.0], np.cumsum(seg)])
        # steps without truth take the length reached so far (they never end a window: their
        # pose is NaN, so the pair is dropped later)
        along = np.fmax.accumulate(np.where(np.isfinite(along), along, -np.inf))
        along[~np.isfinite(along)] = 0.0
    else:
        raise ValueError(f"RPE window unit must be 'm' or 's', got {unit!r}")
    j = np.searchsorted(along, along + delta - 1e-12 * max(1.0, delta), side="left")
    j = np.maximum(j, np.arange(n) + 1)
    return np.where(j < n, j, -1).astype(np.int64)


def relative_errors(
    est: FloatArray, truth: FloatArray, ends: NDArray[np.int64]
) -> tuple[FloatArray, FloatArray]:
    """Translation (m) and rotation (rad) RPE of the windows ``(i, ends[i])`` per step ``i``;
    NaN where the window is open (``-1``) or a pose at either end is missing."""
    e = np.asarray(est, dtype=np.float64)
    g = np.asarray(truth, dtype=np.float64)
    n = len(e)
    trans = np.full(n, np.nan)
    rot = np.full(n, np.nan)
    i = np.flatnonzero(ends >= 0)
    j = ends[i]
    ok = np.all(np.isfinite(e[i]) & np.isfinite(e[j]) & np.isfinite(g[i]) & np.isfinite(g[j]), 1)
    i, j = i[ok], j[ok]
    if i.size:
        # R(θ_i)^T (p_j - p_i) for estimate and truth, then the norm of their difference
        r_e = np.transpose(rotation(e[i, 2]), (0, 2, 1))
        r_g = np.transpose(rotation(g[i, 2]), (0, 2, 1))
        d_e = np.einsum("nab,nb->na", r_e, e[j, :2] - e[i, :2])
        d_g = np.einsum("nab,nb->na", r_g, g[j, :2] - g[i, :2])
        trans[i] = np.linalg.norm(d_e - d_g, axis=1)
        rot[i] = np.abs(wrap((e[j, 2] - e[i, 2]) - (g[j, 2] - g[i, 2])))
    return trans, rot


@dataclass(frozen=True)
class RPE:
    """Per-step relative pose errors of one window (NaN where no window starts)."""

    delta: float
    unit: str
    trans: FloatArray
    rot: FloatArray


def rpe(t: FloatArray, est: FloatArray, truth: FloatArray, delta: float, unit: str) -> RPE:
    """Relative pose error of ``est`` against ``truth`` (both ``(T, 3)`` ``[x, y, yaw]``) over
    windows of ``delta`` metres (``unit="m"``) or seconds (``unit="s"``)."""
    ends = window_ends(t, truth, delta, unit)
    trans, rot = relative_errors(est, truth, ends)
    return RPE(delta, unit, trans, rot)


@dataclass(frozen=True)
class SE2:
    """A rigid transform of the plane: ``p -> R(theta) p + t``, ``yaw -> yaw + theta``."""

    theta: float
    t: FloatArray

    def apply(self, pose: FloatArray) -> FloatArray:
        """The transformed ``(T, >=3)`` poses ``[x, y, yaw, ...]`` (further columns kept)."""
        p = np.array(pose, dtype=np.float64, copy=True)
        r = rotation(self.theta)
        p[:, :2] = p[:, :2] @ r.T + self.t
        p[:, 2] = wrap(p[:, 2] + self.theta)
        return p


def umeyama_se2(est_xy: FloatArray, truth_xy: FloatArray) -> SE2:
    """The least-squares rigid alignment (rotation + translation, no scale) of ``est_xy`` onto
    ``truth_xy`` over the rows where both are finite (Umeyama 1991, eq. 39-42, in 2-D)::

        Σ = (1/n) Σ_k (g_k − μ_g)(e_k − μ_e)ᵀ = U D Vᵀ,   S = diag(1, det(U) det(V)),
        R = U S Vᵀ,   t = μ_g − R μ_e

    Needs two distinct points; raises ``ValueError`` otherwise."""
    e = np.asarray(est_xy, dtype=np.float64)[:, :2]
    g = np.asarray(truth_xy, dtype=np.float64)[:, :2]
    ok = np.all(np.isfinite(e) & np.isfinite(g), axis=1)
    e, g = e[ok], g[ok]
    if len(e) < 2 or np.ptp(e, axis=0).max() == 0:
        raise ValueError("alignment needs at least two distinct positions with truth")
    mu_e, mu_g = e.mean(axis=0), g.mean(axis=0)
    cov = (g - mu_g).T @ (e - mu_e) / len(e)
    u, _, vt = np.linalg.svd(cov)
    s = np.diag([1.0, float(np.sign(np.linalg.det(u) * np.linalg.det(vt)) or 1.0)])
    r = u @ s @ vt
    theta = float(np.arctan2(r[1, 0], r[0, 0]))
    return SE2(theta, mu_g - r @ mu_e)


_TUM_LINE = "%.6f %.6f %.6f 0 0 0 %.9f %.9f"


def tum_lines(t: FloatArray, pose: FloatArray) -> list[str]:
    """TUM lines ``t tx ty tz qx qy qz qw`` of the rows of ``(T, 3)`` ``pose`` that are finite."""
    tt = np.asarray(t, dtype=np.float64)
    p = np.asarray(pose, dtype=np.float64)
    ok = np.isfinite(tt) & np.all(np.isfinite(p[:, :3]), axis=1)
    half = 0.5 * p[ok, 2]
    qz, qw = np.sin(half), np.cos(half)
    rows = np.column_stack([tt[ok], p[ok, 0], p[ok, 1], qz, qw])
    if len(rows) == 0:
        return []
    # one %-format over the whole table: about twice as fast as a format per line
    text = "\n".join([_TUM_LINE] * len(rows)) % tuple(rows.ravel().tolist())
    return text.split("\n")


def write_tum(path: str | Path, t: FloatArray, pose: FloatArray) -> int:
    """Write ``pose`` ``(T, 3)`` at times ``t`` as a TUM trajectory file (atomically); returns
    the number of poses written (rows with a missing value are left out)."""
    lines = tum_lines(t, pose)
    # not flushed to disk one by one, like the run's other files (eval.results.save_run)
    atomic_write_text(path, "\n".join([TUM_HEADER, *lines]) + "\n", fsync=False)
    return len(lines)


def read_tum(path: str | Path) -> tuple[FloatArray, FloatArray]:
    """Times ``(T,)`` and poses ``(T, 3)`` ``[x, y, yaw]`` of a planar TUM file."""
    rows = np.loadtxt(path, comments="#", ndmin=2)
    yaw = 2.0 * np.arctan2(rows[:, 6], rows[:, 7])
    return rows[:, 0], np.column_stack([rows[:, 1], rows[:, 2], wrap(yaw)])
