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

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from datasets.types import Episode
from models.arrays import FloatArray
from models.frames import wrap_angle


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
    """Eq. (6), ``sqrt(cumsum(e^2) / (t + 1))``, over the finite errors so far.

    A step without an error (NaN: no truth there) is left out of both sums rather than making
    every later value NaN; the curve is NaN until the first finite error.
    """
    e = np.asarray(errors, dtype=np.float64)
    ok = np.isfinite(e)
    count = np.cumsum(ok)
    total = np.cumsum(np.where(ok, e * e, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(np.where(count > 0, np.sqrt(total / np.maximum(count, 1)), np.nan))


def ate(estimates: FloatArray, truth: FloatArray) -> FloatArray:
    """Per-step position error (m) against ground truth ``(T, >=2)``; NaN where truth is missing."""
    return np.asarray(
        np.linalg.norm(np.asarray(estimates)[:, :2] - np.asarray(truth)[:, :2], axis=1)
    )


def heading_error(estimates_yaw: FloatArray, truth_yaw: FloatArray) -> FloatArray:
    """Per-step wrapped heading error (rad)."""
    return np.asarray(np.abs(wrap_angle(np.asarray(estimates_yaw) - np.asarray(truth_yaw))))


def chi2_bounds(dof: ArrayLike, level: float = 0.95) -> tuple[FloatArray, FloatArray]:
    """Two-sided ``level`` bounds of a chi-square with ``dof`` degrees of freedom."""
    from scipy.stats import chi2

    tail = 0.5 * (1.0 - level)
    d = np.asarray(dof, dtype=np.float64)
    return np.asarray(chi2.ppf(tail, d)), np.asarray(chi2.ppf(1.0 - tail, d))


def fraction_in_chi2_bounds(values: ArrayLike, dof: ArrayLike, level: float = 0.95) -> float:
    """Fraction of the finite ``values`` inside their chi-square(``dof``) ``level`` bounds
    (``level`` itself for a consistent filter); NaN if none is finite."""
    v = np.asarray(values, dtype=np.float64)
    d = np.broadcast_to(np.asarray(dof, dtype=np.float64), v.shape)
    ok = np.isfinite(v)
    if not np.any(ok):
        return float("nan")
    lo, hi = chi2_bounds(d[ok], level)
    return float(np.mean((v[ok] >= lo) & (v[ok] <= hi)))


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


def time_fraction(mask: NDArray[np.bool_], t: FloatArray, valid: NDArray[np.bool_]) -> float:
    """Fraction of the *time* (not of the steps) where ``mask`` holds, over the valid steps.

    Step ``k`` stands for the interval ``[t_k, t_{k+1})`` (the estimate is held until the next
    step; the last step gets the median interval), so irregular steps are weighted by duration.
    NaN when no step is valid.
    """
    tt = np.asarray(t, dtype=np.float64)
    if tt.size == 0:
        return float("nan")
    gaps = np.diff(tt)
    last = float(np.median(gaps)) if gaps.size else 1.0
    dur = np.concatenate([gaps, [last]])
    v = np.asarray(valid, dtype=bool)
    total = float(np.sum(dur[v]))
    if total <= 0:
        return float("nan")
    return float(np.sum(dur[v & np.asarray(mask, dtype=bool)]) / total)


def convergence_time(
    errors: FloatArray, t: FloatArray, threshold: float = 0.5, hold: float = 10.0
) -> float:
    """First time (s since ``t[0]``) from which the error stays below ``threshold`` for ``hold`` s.

    The error must be finite and below the threshold at every step in ``[tau, tau + hold]``
    (and the run must last that long after ``tau``); NaN if it never converges.
    """
    e = np.asarray(errors, dtype=np.float64)
    tt = np.asarray(t, dtype=np.float64)
    bad = ~(np.isfinite(e) & (e < threshold))
    n = len(e)
    # next_bad[k]: index of the first bad step at or after k (n if none).
    next_bad = np.full(n + 1, n)
    for k in range(n - 1, -1, -1):
        next_bad[k] = k if bad[k] else next_bad[k + 1]
    for k in range(n):
        if bad[k]:
            continue
        # Good until the next bad step, or until the last step if there is none.
        end = tt[next_bad[k]] if next_bad[k] < n else tt[n - 1]
        if end - tt[k] >= hold:
            return float(tt[k] - tt[0])
    return float("nan")


# -- trajectory metrics by name -----------------------------------------------------------------


@dataclass(frozen=True)
class TrajectoryMetric:
    """A scalar metric of ``(T, 3)`` poses on an episode: its reference and its function."""

    description: str
    needs: str  # "expected_path" or "truth"
    fn: Callable[[FloatArray, Episode], float]


def _path_rmse(poses: FloatArray, ep: Episode) -> float:
    assert ep.scenario.expected_path is not None
    return rmse(path_error(poses, ep.scenario.expected_path))


def _ate_rmse(poses: FloatArray, ep: Episode) -> float:
    return rmse(ate(poses, np.asarray(ep.truth)))


def _heading_rmse(poses: FloatArray, ep: Episode) -> float:
    truth = np.asarray(ep.truth)
    return rmse(heading_error(np.asarray(poses)[:, 2], truth[:, 2]))


def _ate_max(poses: FloatArray, ep: Episode) -> float:
    err = ate(poses, np.asarray(ep.truth))
    finite = err[np.isfinite(err)]
    return float(np.max(finite)) if finite.size else float("nan")


def _final_ate(poses: FloatArray, ep: Episode) -> float:
    return float(ate(poses, np.asarray(ep.truth))[-1])


#: Every named trajectory metric; the run's metrics.json, the grader's rubric and the benchmark
#: all compute them here.
TRAJECTORY_METRICS: dict[str, TrajectoryMetric] = {
    "path_rmse": TrajectoryMetric(
        "RMS distance to the expected path (m)", "expected_path", _path_rmse
    ),
    "ate_rmse": TrajectoryMetric("RMS position error against ground truth (m)", "truth", _ate_rmse),
    "heading_rmse": TrajectoryMetric(
        "RMS heading error against ground truth (rad)", "truth", _heading_rmse
    ),
    "ate_max": TrajectoryMetric(
        "largest position error against ground truth (m)", "truth", _ate_max
    ),
    "final_ate": TrajectoryMetric("position error at the last step (m)", "truth", _final_ate),
}


def trajectory_metric(name: str, poses: FloatArray, episode: Episode) -> float | None:
    """The named metric of ``(T, >=3)`` poses on ``episode``; None where its reference (the
    expected path or the ground truth) is missing. Unknown names raise ``KeyError``."""
    spec = TRAJECTORY_METRICS[name]
    if spec.needs == "truth" and not episode.has_truth:
        return None
    if spec.needs == "expected_path" and episode.scenario.expected_path is None:
        return None
    return spec.fn(np.asarray(poses, dtype=np.float64), episode)
