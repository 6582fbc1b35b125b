"""Figures of one run: the trajectory map (report Fig. 2/3) and the error plot (Fig. 4/5).

They read a saved :class:`~eval.results.RunResult`, so they can be redrawn without re-running.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Ellipse

from eval.results import RunResult


def _save(fig: plt.Figure, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)


def _score(m: dict[str, object]) -> str:
    """The headline score of a run for a title: path RMSE, else ATE RMSE."""
    parts = []
    for key, label in (("path_rmse", "path RMSE"), ("ate_rmse", "ATE RMSE")):
        value = m.get(key)
        if isinstance(value, int | float):
            parts.append(f"{label} {value:.3f} m")
    return ", ".join(parts) if parts else "no reference to score against"


def covariance_ellipse(
    mean: np.ndarray, cov: np.ndarray, n_std: float = 2.0, **kw: object
) -> Ellipse:
    """The ``n_std``-sigma ellipse of a 2-D Gaussian."""
    vals, vecs = np.linalg.eigh(cov)
    vals = np.clip(vals, 0.0, None)
    angle = float(np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1])))
    return Ellipse(
        (float(mean[0]), float(mean[1])),
        2 * n_std * float(np.sqrt(vals[1])),
        2 * n_std * float(np.sqrt(vals[0])),
        angle=angle,
        **kw,
    )


def ellipse_scale(covs: list[np.ndarray], extent: float) -> float:
    """A round magnification (1, 2, 5, 10, 20, ...) making the median 2σ ellipse readable.

    A Kalman filter with a 7.5 mm lidar is confident to a few centimetres: its true-size
    ellipses vanish on a 10 m map. The plot then magnifies every ellipse by the same factor and
    says so in the legend; factor 1 when the median semi-major axis is already >= 1.5% of the
    map's extent.
    """
    if not covs or not extent > 0:
        return 1.0
    axes = [2.0 * float(np.sqrt(max(np.linalg.eigvalsh(c)[-1], 0.0))) for c in covs]
    median = float(np.median(axes))
    target = 0.015 * extent
    if not np.isfinite(median) or median <= 0 or median >= target:
        return 1.0
    for decade in 10.0 ** np.arange(0, 7):
        for mult in (1.0, 2.0, 5.0):
            if median * mult * decade >= target:
                return float(mult * decade)
    return 1.0


def plot_trajectory(result: RunResult, path: Path) -> None:
    """Expected path, GPS, truth (if any), estimate, and the belief every N steps."""
    a = result.arrays
    m = result.metrics
    fig, ax = plt.subplots(figsize=(7.5, 7.8))
    snap_keys = sorted(k for k in a if k.startswith("snap_particles_"))
    for i, key in enumerate(snap_keys):
        pts = a[key]
        ax.scatter(
            pts[:, 0],
            pts[:, 1],
            s=2,
            c="tab:gray",
            alpha=0.35,
            lw=0,
            label="particles (every 50 steps)" if i == 0 else None,
        )
    cov_keys = sorted(k for k in a if k.startswith("snap_cov_"))
    covs = [np.asarray(a[k][:2, :2], dtype=np.float64) for k in cov_keys]
    # The map's extent: the expected path's, or the estimate's on datasets without one.
    est_xy = a["pose"] if "pose" in a else a["means"]
    extent_xy = a["expected_path"] if "expected_path" in a else est_xy[:, :2]
    extent = np.asarray(extent_xy, dtype=np.float64)
    extent = extent[np.all(np.isfinite(extent), axis=1)]
    scale = ellipse_scale(covs, float(np.ptp(extent, axis=0).max()) if len(extent) else 1.0)
    for i, (key, cov) in enumerate(zip(cov_keys, covs, strict=True)):
        step = key.removeprefix("snap_cov_")
        label = "2σ covariance" + (f" ×{scale:g}" if scale != 1 else "") + " (every 50 steps)"
        ell = covariance_ellipse(
            a[f"snap_mean_{step}"][:2],
            cov * scale**2,
            fill=False,
            color="tab:purple",
            lw=1,
            label=label if i == 0 else None,
        )
        ax.add_patch(ell)
    if "expected_path" in a:
        path_xy = a["expected_path"]
        ax.plot(path_xy[:, 0], path_xy[:, 1], "k--", lw=1.2, label="expected path")
    if "gps" in a and np.isfinite(a["gps"]).any():
        ax.plot(a["gps"][:, 0], a["gps"][:, 1], ".", color="tab:orange", ms=2, label="GPS")
    if "truth" in a and np.isfinite(a["truth"]).any():
        ax.plot(
            a["truth"][:, 0], a["truth"][:, 1], "-", color="tab:green", lw=1, label="ground truth"
        )
    est = a["pose"] if "pose" in a else a["means"]  # older runs saved only the state
    ax.plot(est[:, 0], est[:, 1], "-", color="tab:blue", lw=1.4, label=f"{m['estimator']} estimate")
    lm = a["landmarks"]
    ax.plot(lm[:, 0], lm[:, 1], "r^", ms=8, label="landmark")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    title = f"{m['estimator']}"
    if m.get("particles"):
        title += f", {m['particles']} particles"
    title += f", {m.get('start', '?')} start — {_score(m)}"
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(
        loc="upper center",
        bbox_to_anchor=(0.5, -0.09),
        ncol=3,
        fontsize=8,
        markerscale=2,
        frameon=False,
    )
    fig.tight_layout()
    _save(fig, path)


def plot_error(result: RunResult, path: Path) -> None:
    """Running RMSE (eq. 6) and per-step residuals over time."""
    s = result.steps
    fig, ax = plt.subplots(figsize=(8.0, 4.5))
    if s["path_error"].notna().any():
        ax.plot(s["t"], s["path_error"], ".", ms=2, color="tab:gray", label="path error per step")
        ax.plot(
            s["t"],
            s["running_rmse"],
            "-",
            color="tab:blue",
            lw=1.5,
            label="running path RMSE (eq. 6)",
        )
    if "ate_error" in s and s["ate_error"].notna().any():
        ax.plot(
            s["t"],
            s["ate_error"],
            "-",
            color="tab:green",
            lw=0.8,
            alpha=0.8,
            label="error vs ground truth",
        )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("error [m]")
    m = result.metrics
    ax.set_title(f"{m['estimator']}: {_score(m)}", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    _save(fig, path)
