"""Figures of a comparison report, drawn from saved results only (never re-running filters).

Recommended import: ``from eval import report_figures``.

Each ``plot_*`` function draws onto a given matplotlib ``Axes`` so a caller (the sweep report,
the grading harness's class report) can compose them; :func:`new_figure` and :func:`save_png`
are the shared figure conventions (size, dpi, atomic write).
"""

from __future__ import annotations

import io
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from datasets.atomic import atomic_write_bytes

#: dpi of report figures: at the size they are shown in report.html (<= 900 px wide), text
#: stays at about the size of the page's own.
DPI = 110
START_COLORS = {"known": "tab:blue", "unknown": "tab:orange"}
START_STYLES = {"known": "-", "unknown": "--"}
REF_STYLES = {"known": ":", "unknown": "-."}
ESTIMATOR_COLORS = {"pf": "tab:blue", "ekf": "tab:red", "ukf": "tab:purple"}
_CYCLE = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def color_for(label: str, i: int) -> str:
    """A stable color per estimator name; the default cycle for anything else."""
    return ESTIMATOR_COLORS.get(label, _CYCLE[i % len(_CYCLE)])


def new_figure(width: float = 8.0, height: float = 4.8) -> tuple[Figure, Axes]:
    fig, ax = plt.subplots(figsize=(width, height))
    return fig, ax


def png_bytes(fig: Figure) -> bytes:
    """The figure as PNG bytes (and the figure closed)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def save_png(fig: Figure, path: Path) -> bytes:
    """Write the figure atomically as PNG; returns the bytes (for embedding)."""
    data = png_bytes(fig)
    atomic_write_bytes(path, data)
    return data


def _maybe_log_y(ax: Axes, values: Sequence[float], ratio: float = 20.0) -> None:
    v = np.asarray([x for x in values if math.isfinite(x) and x > 0])
    if v.size and v.max() / v.min() > ratio:
        ax.set_yscale("log")


@dataclass(frozen=True)
class Curve:
    """A mean over seeds with its confidence band, against ``x``."""

    label: str
    x: np.ndarray
    mean: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    color: str | None = None
    style: str = "-"
    lw: float = 1.6


@dataclass(frozen=True)
class Reference:
    """A horizontal reference (an estimator without particles) with its confidence band."""

    label: str
    mean: float
    lo: float
    hi: float
    color: str | None = None
    style: str = ":"


def _band(ax: Axes, c: Curve, marker: str | None) -> None:
    (line,) = ax.plot(
        c.x, c.mean, c.style, color=c.color, marker=marker, ms=4, lw=c.lw, label=c.label
    )
    ok = np.isfinite(c.lo) & np.isfinite(c.hi)
    if ok.any():
        lo, hi = np.where(ok, c.lo, c.mean), np.where(ok, c.hi, c.mean)
        ax.fill_between(c.x, lo, hi, color=line.get_color(), alpha=0.18, lw=0)


def plot_particles_vs_rmse(
    ax: Axes,
    curves: Sequence[Curve],
    references: Sequence[Reference] = (),
    *,
    ylabel: str = "path RMSE [m]",
) -> None:
    """The report's Fig. 6: particles (log x) against RMSE, mean with 95% CI bands per curve;
    ``references`` are estimators without particles (EKF, UKF), drawn as horizontal lines
    with their band."""
    values: list[float] = []
    for c in curves:
        _band(ax, c, marker="o")
        values += [*c.mean, *c.lo[np.isfinite(c.lo)], *c.hi[np.isfinite(c.hi)]]
    for i, r in enumerate(references):
        line = ax.axhline(
            r.mean, color=r.color or color_for(r.label, i + 5), ls=r.style, lw=1.6, label=r.label
        )
        if math.isfinite(r.lo) and math.isfinite(r.hi) and r.hi > r.lo:
            ax.axhspan(r.lo, r.hi, color=line.get_color(), alpha=0.12, lw=0)
        values += [r.mean]
    ax.set_xscale("log")
    _maybe_log_y(ax, values)
    ax.set_xlabel("number of particles (log scale)")
    ax.set_ylabel(ylabel + (" (log scale)" if ax.get_yscale() == "log" else ""))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="best")


def plot_running(
    ax: Axes, curves: Sequence[Curve], *, ylabel: str = "running path RMSE [m]"
) -> None:
    """Running RMSE (eq. 6) over time, mean over seeds with its 95% CI band per curve."""
    values: list[float] = []
    for c in curves:
        _band(ax, c, marker=None)
        tail = c.mean[len(c.mean) // 10 :]
        values += [float(np.nanmin(tail)), float(np.nanmax(c.mean))] if tail.size else []
    ax.set_xlabel("time [s]")
    _maybe_log_y(ax, values)
    ax.set_ylabel(ylabel + (" (log scale)" if ax.get_yscale() == "log" else ""))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")


@dataclass(frozen=True)
class Track:
    """One estimated trajectory to overlay: label, ``(T, >=2)`` positions, color."""

    label: str
    xy: np.ndarray
    color: str | None = None
    lw: float = 1.3


def plot_tracks(
    ax: Axes,
    tracks: Sequence[Track],
    *,
    expected_path: np.ndarray | None = None,
    gps: np.ndarray | None = None,
    truth: np.ndarray | None = None,
    landmarks: np.ndarray | None = None,
) -> None:
    """Estimated trajectories over the expected path, GPS and (if any) ground truth; a map:
    equal aspect, metres on both axes."""
    if expected_path is not None and len(expected_path):
        ax.plot(expected_path[:, 0], expected_path[:, 1], "k--", lw=1.2, label="expected path")
    if gps is not None and np.isfinite(gps).any():
        ax.plot(gps[:, 0], gps[:, 1], ".", color="tab:orange", ms=2, alpha=0.6, label="GPS")
    if truth is not None and np.isfinite(truth).any():
        ax.plot(truth[:, 0], truth[:, 1], "-", color="tab:green", lw=1, label="ground truth")
    for tr in tracks:
        ax.plot(tr.xy[:, 0], tr.xy[:, 1], "-", color=tr.color, lw=tr.lw, alpha=0.9, label=tr.label)
    if landmarks is not None and len(landmarks):
        ax.plot(
            landmarks[:, 0],
            landmarks[:, 1],
            "r^",
            ms=8 if len(landmarks) < 5 else 5,
            label="landmark" if len(landmarks) == 1 else "landmarks",
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(
        loc="upper center",
        bbox_to_anchor=(0.5, -0.1),
        ncol=2,
        fontsize=8,
        markerscale=2,
        frameon=False,
    )


def band_over_runs(series: Sequence[pd.Series | np.ndarray], confidence: float = 0.95) -> tuple:
    """Per-step mean and Student-t CI over runs of equal length (truncated to the shortest),
    clipped to the range of the runs at that step: a band never leaves the data it summarises
    (an RMSE band on a log axis never dips towards 0, nor below the lowest run)."""
    from scipy import stats as st

    n_t = min(len(s) for s in series)
    y = np.vstack([np.asarray(s, dtype=np.float64)[:n_t] for s in series])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN steps stay NaN
        mean = np.nanmean(y, axis=0)
        y_min, y_max = np.nanmin(y, axis=0), np.nanmax(y, axis=0)
    n = np.sum(np.isfinite(y), axis=0)
    if y.shape[0] < 2:
        nan = np.full(n_t, np.nan)
        return mean, nan, nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        sd = np.nanstd(y, axis=0, ddof=1)
    half = st.t.ppf((1 + confidence) / 2, np.maximum(n - 1, 1)) * sd / np.sqrt(np.maximum(n, 1))
    half = np.where(n >= 2, half, np.nan)
    return mean, np.fmax(mean - half, y_min), np.fmin(mean + half, y_max)
