"""The filter engineer's first look at one run: ``diagnostics.png``, from its saved results.

Recommended import: ``from eval.diagnostics import diagnostics_figure, write_diagnostics``.

Six panels, left column the errors, right column the consistency checks:

* the error of each pose component (x, y, yaw; the estimate minus the truth, yaw wrapped) with
  the filter's own ±2σ band (``σ`` from the reported covariance). A consistent filter's error
  stays inside its band about 95% of the time; an error that leaves it for long is
  overconfidence, a band far wider than the error is underconfidence. Without ground truth the
  bands are drawn around zero;
* the position NEES ``eᵀP⁻¹e`` per step against the two-sided 95% chi-square(2) bounds;
* the NIS of each Kalman update against its own 95% chi-square bounds (its degrees of freedom
  are the number of measurement components of the step); particle filters have none;
* the effective sample size ``ESS = 1 / Σ w²`` of a particle filter with its resampling events
  and threshold (``resample_threshold × particles``; without one it resamples after every
  update).

It reads :class:`eval.results.RunResult` (``steps.csv``, ``belief.npz``, ``metrics.json``), so
old runs can be drawn again and reports draw it for any saved run.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from eval.metrics import chi2_bounds
from eval.results import RunResult
from models.angles import wrap
from models.frames import rotation

#: Two-sided 95% bounds of a chi-square(2) variable (position NEES).
NEES_LO, NEES_HI = (float(b) for b in chi2_bounds(2))
DIAGNOSTICS_FILE = "diagnostics.png"


def pose_sigmas(result: RunResult) -> np.ndarray:
    """Standard deviations ``(T, 3)`` of the scored pose ``[x, y, yaw]`` (rotated with the
    estimate when the run was aligned onto the truth)."""
    a = result.arrays
    idx = list(np.asarray(a.get("pose_indices", [0, 1, 2]), dtype=int))
    covs = np.asarray(a["covs"], dtype=np.float64)[:, idx][:, :, idx]
    theta = result.metrics.get("align_yaw")
    if result.metrics.get("aligned") and theta is not None:
        r = np.eye(3)
        r[:2, :2] = rotation(float(theta))
        covs = r @ covs @ r.T
    var = np.diagonal(covs, axis1=1, axis2=2)
    return np.asarray(np.sqrt(np.clip(var, 0.0, None)))


def pose_errors(result: RunResult) -> np.ndarray | None:
    """Estimate minus truth ``(T, 3)`` per component (yaw wrapped); None without truth."""
    truth = result.arrays.get("truth")
    if truth is None or not np.isfinite(truth).any():
        return None
    s = result.steps
    est = s[["x", "y", "yaw"]].to_numpy(dtype=np.float64)
    err = est - np.asarray(truth, dtype=np.float64)[:, :3]
    err[:, 2] = wrap(err[:, 2])
    return err


def _error_panel(
    ax: Axes, t: np.ndarray, err: np.ndarray | None, sigma: np.ndarray, name: str, unit: str
) -> None:
    ax.fill_between(t, -2 * sigma, 2 * sigma, color="tab:blue", alpha=0.2, lw=0, label="±2σ")
    if err is not None:
        inside = np.abs(err) <= 2 * sigma
        ok = np.isfinite(err) & np.isfinite(sigma)
        frac = float(np.mean(inside[ok])) if ok.any() else float("nan")
        ax.plot(t, err, "-", color="k", lw=0.8, label=f"error ({frac:.0%} inside ±2σ)")
    else:
        ax.text(0.5, 0.9, "no ground truth", transform=ax.transAxes, ha="center", fontsize=8)
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set_ylabel(f"{name} [{unit}]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")


def _nees_panel(ax: Axes, t: np.ndarray, nees: np.ndarray) -> None:
    ok = np.isfinite(nees)
    if not ok.any():
        ax.text(
            0.5,
            0.5,
            "no NEES (needs ground truth and a covariance)",
            ha="center",
            transform=ax.transAxes,
            fontsize=8,
        )
    else:
        inside = float(np.mean((nees[ok] >= NEES_LO) & (nees[ok] <= NEES_HI)))
        ax.plot(
            t[ok],
            nees[ok],
            ".",
            ms=2,
            color="tab:purple",
            label=f"position NEES ({inside:.0%} inside)",
        )
        for b in (NEES_LO, NEES_HI):
            ax.axhline(b, color="tab:red", ls="--", lw=0.9)
        ax.plot([], [], "--", color="tab:red", lw=0.9, label="95% χ²(2) bounds")
        ax.set_yscale("log")
        ax.legend(fontsize=7, loc="upper right")
    ax.set_ylabel("NEES")
    ax.grid(True, which="both", alpha=0.3)


def _nis_panel(ax: Axes, t: np.ndarray, nis: np.ndarray, dof: np.ndarray) -> None:
    ok = np.isfinite(nis) & (dof > 0)
    if not ok.any():
        ax.text(
            0.5,
            0.5,
            "no NIS (a particle filter, or no Kalman update)",
            ha="center",
            transform=ax.transAxes,
            fontsize=8,
        )
    else:
        lo, hi = chi2_bounds(dof[ok])
        inside = float(np.mean((nis[ok] >= lo) & (nis[ok] <= hi)))
        ax.plot(t[ok], nis[ok], ".", ms=2, color="tab:green", label=f"NIS ({inside:.0%} inside)")
        ax.plot(t[ok], lo, "-", color="tab:red", lw=0.6, drawstyle="steps-mid")
        ax.plot(
            t[ok],
            hi,
            "-",
            color="tab:red",
            lw=0.6,
            drawstyle="steps-mid",
            label="95% χ²(dof) bounds",
        )
        ax.set_yscale("log")
        ax.legend(fontsize=7, loc="upper right")
    ax.set_ylabel("NIS")
    ax.grid(True, which="both", alpha=0.3)


def _ess_panel(ax: Axes, result: RunResult, t: np.ndarray) -> None:
    s, m = result.steps, result.metrics
    ess = s["ess"].to_numpy(dtype=np.float64) if "ess" in s else np.full(len(t), np.nan)
    if not m.get("particles") or not np.isfinite(ess).any():
        ax.text(
            0.5,
            0.5,
            "no particles (a Kalman filter): no ESS",
            ha="center",
            transform=ax.transAxes,
            fontsize=8,
        )
        ax.set_ylabel("ESS")
        return
    n = float(m["particles"])
    ax.plot(t, ess, "-", color="tab:blue", lw=0.8, label="ESS")
    thr = (m.get("config") or {}).get("resample_threshold")
    if thr is not None:
        ax.axhline(
            float(thr) * n, color="tab:red", ls="--", lw=0.9, label=f"threshold {float(thr):g} × N"
        )
    res = s["resampled"].astype(bool).to_numpy() if "resampled" in s else np.zeros(len(t), bool)
    if res.any():
        ax.plot(
            t[res],
            np.full(int(res.sum()), n),
            "|",
            color="tab:orange",
            ms=6,
            label=f"resampled ({int(res.sum())}×)",
        )
    ax.set_ylim(0, n * 1.08)
    ax.set_ylabel(f"ESS (N = {int(n)})")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")


def diagnostics_figure(result: RunResult) -> Figure:
    """The six-panel diagnostics figure of one saved run (see the module docstring)."""
    s = result.steps
    t = s["t"].to_numpy(dtype=np.float64)
    t = t - t[0] if t.size else t
    sigma = pose_sigmas(result)
    err = pose_errors(result)
    fig, axes = plt.subplots(3, 2, figsize=(11.0, 8.0), sharex=True)
    for i, (name, unit) in enumerate((("x error", "m"), ("y error", "m"), ("yaw error", "rad"))):
        _error_panel(axes[i, 0], t, None if err is None else err[:, i], sigma[:, i], name, unit)
    _nees_panel(axes[0, 1], t, s["nees"].to_numpy(dtype=np.float64))
    nis = s["nis"].to_numpy(dtype=np.float64) if "nis" in s else np.full(len(t), np.nan)
    dof = s["nis_dof"].to_numpy() if "nis_dof" in s else np.zeros(len(t), int)
    _nis_panel(axes[1, 1], t, nis, np.nan_to_num(dof).astype(int))
    _ess_panel(axes[2, 1], result, t)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    m = result.metrics
    what = str(m.get("estimator", "?"))
    if m.get("particles"):
        what += f", {m['particles']} particles"
    fig.suptitle(
        f"{what}, {m.get('start', '?')} start, seed {m.get('seed', '?')} on "
        f"{m.get('dataset', '?')}" + (" (aligned onto the truth)" if m.get("aligned") else ""),
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def write_diagnostics(result: RunResult, path: str | Path) -> None:
    """Draw :func:`diagnostics_figure` into ``path`` (PNG, written atomically)."""
    from eval.report_figures import save_png

    save_png(diagnostics_figure(result), Path(path))
