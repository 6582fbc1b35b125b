"""``belief.gif``: the belief over time, with the truth and the measurements (``output.animation``).

Recommended import: ``from eval.animation import write_animation``.

One frame every ``output.animation_every`` steps (default 10): the particles (a particle
filter; at most :data:`MAX_PARTICLES` of them drawn) or the 2σ ellipse of the position (a Kalman
filter, magnified by a stated round factor when it would be too small to see, as in
``trajectory.png``), the estimate's and the truth's tracks so far, and the step's measurements
as rays from the estimate to where each puts its landmark (range-bearing rows ``[landmark,
range, bearing]``: ``p̂ + r (cos(θ̂ + b), sin(θ̂ + b))``; lidar offsets ``z`` of the pylon models:
``p̂ + R(θ̂) z`` in the global frame). A ray that misses its landmark shows the estimate's error
(or an outlier) at a glance.

Written with matplotlib's Pillow writer at 80 dpi, 5 × 5 inches: the default run (1010 steps,
101 frames) makes a GIF of about one to two MB. Off by default (it takes seconds, not
milliseconds).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter

from eval.plots import covariance_ellipse, ellipse_scale
from models.frames import lidar_to_global

if TYPE_CHECKING:
    from eval.runner import Executed

ANIMATION_FILE = "belief.gif"
#: Particles drawn per frame (a random subset, the same generator every run): more add bytes,
#: not information.
MAX_PARTICLES = 1500
FPS = 10
DPI = 80


def measurement_points(measurement: str, rows: np.ndarray, pose: np.ndarray) -> np.ndarray | None:
    """Where each measurement row puts its landmark, seen from ``pose`` ``[x, y, yaw]``:
    ``(K, 2)``; None for a measurement model this figure does not know."""
    r = np.asarray(rows, dtype=np.float64)
    if r.size == 0:
        return np.zeros((0, 2))
    x, y, yaw = (float(v) for v in pose[:3])
    if measurement == "range_bearing" and r.shape[1] >= 3:
        ang = yaw + r[:, 2]
        return np.column_stack([x + r[:, 1] * np.cos(ang), y + r[:, 1] * np.sin(ang)])
    if measurement in ("seed", "lidar_frame") and r.shape[1] >= 2:
        return np.asarray(lidar_to_global(r[:, :2], yaw)) + np.array([x, y])
    return None


def write_animation(done: Executed, path: str | Path, every: int = 10) -> int:
    """Write the GIF of a finished run (:func:`eval.runner.execute`); returns its frame count."""
    if every < 1:
        raise ValueError(f"animation_every must be >= 1, got {every}")
    fr, ep, res = done.filter_result, done.episode, done.result
    pose = res.steps[["x", "y", "yaw"]].to_numpy(dtype=np.float64)
    idx = list(np.asarray(res.arrays["pose_indices"], dtype=int))
    frames = [k for k in sorted(fr.snapshots) if k % every == 0 or k == fr.n_steps - 1]
    meas_name = str((res.metrics.get("config") or {}).get("measurement", {}).get("name", ""))
    truth = ep.truth if ep.has_truth else None
    lm = np.asarray(ep.scenario.landmarks, dtype=np.float64).reshape(-1, 2)
    pick = np.random.default_rng(0)

    # the map's extent: everything the animation will show
    pts = [pose[:, :2], lm]
    if truth is not None:
        pts.append(truth[:, :2])
    if ep.scenario.expected_path is not None:
        pts.append(np.asarray(ep.scenario.expected_path))
    allp = np.vstack(pts)
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pad = 0.08 * float(max(hi - lo)) + 0.5
    covs = [
        np.asarray(fr.snapshots[k].cov)[np.ix_(idx[:2], idx[:2])]
        for k in frames
        if fr.snapshots[k].cov is not None and fr.snapshots[k].particles is None
    ]
    scale = ellipse_scale(covs, float(max(hi - lo)))

    fig, ax = plt.subplots(figsize=(5.0, 5.0))

    def draw(i: int) -> list[Any]:
        k = frames[i]
        ax.clear()
        if ep.scenario.expected_path is not None:
            e = np.asarray(ep.scenario.expected_path)
            ax.plot(e[:, 0], e[:, 1], "k--", lw=0.8, label="expected path")
        ax.plot(lm[:, 0], lm[:, 1], "r^", ms=6, label="landmarks")
        if truth is not None:
            ax.plot(
                truth[: k + 1, 0], truth[: k + 1, 1], "-", color="tab:green", lw=1.0, label="truth"
            )
        ax.plot(pose[: k + 1, 0], pose[: k + 1, 1], "-", color="tab:blue", lw=1.0, label="estimate")
        snap = fr.snapshots[k]
        if snap.particles is not None:
            p = np.asarray(snap.particles)[:, idx[:2]]
            if len(p) > MAX_PARTICLES:
                p = p[pick.choice(len(p), MAX_PARTICLES, replace=False)]
            ax.scatter(p[:, 0], p[:, 1], s=2, c="0.35", alpha=0.5, lw=0, label="particles")
        elif snap.mean is not None and snap.cov is not None:
            mean = np.asarray(snap.mean)[idx[:2]]
            cov = np.asarray(snap.cov)[np.ix_(idx[:2], idx[:2])]
            label = "2σ ellipse" + (f" ×{scale:g}" if scale != 1 else "")
            ax.add_patch(
                covariance_ellipse(
                    mean, cov * scale**2, fill=False, color="tab:purple", lw=1.2, label=label
                )
            )
        seen = measurement_points(meas_name, ep.measurements[k], pose[k])
        if seen is not None and len(seen):
            for j, q in enumerate(seen):
                ax.plot(
                    [pose[k, 0], q[0]],
                    [pose[k, 1], q[1]],
                    "-",
                    color="tab:orange",
                    lw=0.8,
                    label="measurements" if j == 0 else None,
                )
            ax.plot(seen[:, 0], seen[:, 1], "x", color="tab:orange", ms=5)
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal")
        ax.set_title(
            f"{res.metrics.get('estimator', '?')}: t = {fr.t[k] - fr.t[0]:.1f} s", fontsize=9
        )
        ax.legend(fontsize=6, loc="upper right", framealpha=0.6)
        ax.tick_params(labelsize=7)
        return []

    anim = FuncAnimation(fig, draw, frames=len(frames), blit=False)
    out = Path(path)
    tmp = out.with_name(f".{out.name}.tmp.gif")
    try:
        anim.save(tmp, writer=PillowWriter(fps=FPS), dpi=DPI)
        tmp.replace(out)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return len(frames)
