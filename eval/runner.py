"""One evaluation run: config -> dataset, estimator, prior -> filter -> metrics, files, figures.

Recommended import: ``from eval.runner import run``.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from datasets.types import Episode
from estimators.base import PathReporting
from estimators.run import FilterResult, run_filter
from eval import interrupt, metrics, parts, trajectory, version, wiring
from eval.results import RunResult, save_run
from eval.settings import EvaluationSettings

#: The defaults of the ``evaluation`` settings a config may leave out
#: (:class:`eval.settings.EvaluationSettings`).
EVALUATION_DEFAULTS: dict[str, Any] = dataclasses.asdict(EvaluationSettings())


def make_rng(seed: int) -> np.random.Generator:
    """The run's generator: PCG64 seeded through a SeedSequence (same seed, same numbers)."""
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise wiring.ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    return np.random.default_rng(np.random.SeedSequence(seed))


def _nis_metrics(fr: FilterResult) -> dict[str, Any]:
    """Kalman filters' NIS: mean NIS per degree of freedom (1 if consistent) and the fraction of
    updates inside the two-sided 95 % chi-square bounds (0.95 if consistent); null otherwise."""
    if fr.nis is None or fr.nis_dof is None:
        return {"nis_mean_per_dof": None, "nis_in_bounds": None, "nis_steps": None}
    ok = np.isfinite(fr.nis) & (fr.nis_dof > 0)
    if not np.any(ok):
        return {"nis_mean_per_dof": None, "nis_in_bounds": None, "nis_steps": None}
    nis, dof = fr.nis[ok], fr.nis_dof[ok]
    return {
        "nis_mean_per_dof": float(np.sum(nis) / np.sum(dof)),
        "nis_in_bounds": metrics.fraction_in_chi2_bounds(nis, dof),
        "nis_steps": int(nis.size),
    }


@dataclass(frozen=True)
class Scoring:
    """The pose the metrics score (aligned onto the truth if asked), the trajectory metrics
    and their per-step columns."""

    pose: np.ndarray
    metrics: dict[str, Any]
    columns: dict[str, np.ndarray]


def trajectory_scoring(
    cfg: dict[str, Any], episode: Episode, t: np.ndarray, pose: np.ndarray
) -> Scoring:
    """RPE over the ``evaluation`` windows and, with ``evaluation.align``, the SE(2) alignment
    of the estimate onto the truth (see :mod:`eval.trajectory`)."""
    ev = {**EVALUATION_DEFAULTS, **(cfg.get("evaluation") or {})}
    n = len(t)
    nan = np.full(n, np.nan)
    truth = episode.truth if episode.has_truth else None
    metrics_out: dict[str, Any] = {
        "aligned": False,
        "rpe_distance_m": float(ev["rpe_distance"]),
        "rpe_time_s": float(ev["rpe_time"]),
    }
    if truth is not None and ev["align"]:
        try:
            se2 = trajectory.umeyama_se2(pose[:, :2], truth[:, :2])
        except ValueError as exc:
            raise wiring.ConfigError(f"evaluation.align: {exc}") from exc
        pose = se2.apply(pose)
        metrics_out.update(aligned=True, align_yaw=se2.theta, align_t=se2.t.tolist())
    cols: dict[str, np.ndarray] = {}
    for key, delta, unit in (
        ("dist", float(ev["rpe_distance"]), "m"),
        ("time", float(ev["rpe_time"]), "s"),
    ):
        if truth is not None:
            r = trajectory.rpe(t, pose, truth, delta, unit)
            trans, rot = r.trans, r.rot
        else:
            trans, rot = nan, nan
        cols[f"rpe_trans_{key}"] = trans
        cols[f"rpe_rot_{key}"] = rot
        metrics_out[f"rpe_{key}_trans_rmse"] = metrics.rmse(trans) if truth is not None else None
        metrics_out[f"rpe_{key}_rot_rmse"] = metrics.rmse(rot) if truth is not None else None
    return Scoring(pose, metrics_out, cols)


def summarize(
    cfg: dict[str, Any], episode: Episode, fr: FilterResult, state_pose: tuple[int, int, int]
) -> tuple[dict[str, Any], pd.DataFrame]:
    """Metrics dict and the per-step table of a finished filter run."""
    ix, iy, iyaw = state_pose
    pose = fr.means[:, [ix, iy, iyaw]]
    scoring = trajectory_scoring(cfg, episode, fr.t, pose)
    pose = scoring.pose
    expected = episode.scenario.expected_path
    path_err = (
        metrics.path_error(pose, expected) if expected is not None else np.full(fr.n_steps, np.nan)
    )
    has_truth = episode.has_truth
    truth = episode.truth if has_truth else None
    ate_err = metrics.ate(pose, truth) if truth is not None else np.full(fr.n_steps, np.nan)
    head_err = (
        metrics.heading_error(pose[:, 2], truth[:, 2])
        if truth is not None
        else np.full(fr.n_steps, np.nan)
    )
    pose_covs = fr.covs[:, [ix, iy]][:, :, [ix, iy]]
    if scoring.metrics["aligned"]:  # the covariance turns with the estimate
        r = trajectory.rotation(scoring.metrics["align_yaw"])
        pose_covs = r @ pose_covs @ r.T
    nees = (
        metrics.position_nees(pose, pose_covs, truth)
        if truth is not None
        else np.full(fr.n_steps, np.nan)
    )
    finite_nees = nees[np.isfinite(nees)]
    est_name = parts.label(cfg["estimator"])
    is_pf = wiring.uses_particles(cfg["estimator"])

    def takes(name: str) -> bool:
        return wiring.estimator_takes(cfg["estimator"], name)

    ll = fr.log_likelihood[np.isfinite(fr.log_likelihood)]
    n_rows = int(
        sum(
            len(m)
            for m, ok in zip(episode.measurements, np.isfinite(fr.log_likelihood), strict=True)
            if ok
        )
    )
    counts = fr.particle_count
    if is_pf and (counts is None or not np.any(counts)):
        counts = np.full(fr.n_steps, int(cfg["particles"]), dtype=np.int64)
    m: dict[str, Any] = {
        "estimator": est_name,
        "dataset": episode.name,
        "dataset_source": episode.source,
        "particles": cfg["particles"] if is_pf else None,
        "resampler": parts.label(cfg["resampler"]) if takes("resampler") else None,
        "extractor": parts.label(cfg["extractor"]) if takes("extractor") else None,
        "motion": parts.label(cfg["motion"]),
        "measurement": parts.label(cfg["measurement"]),
        "start": parts.label(cfg["start"]),
        "seed": cfg["seed"],
        "path_rmse": metrics.trajectory_metric("path_rmse", pose, episode),
        "ate_rmse": metrics.trajectory_metric("ate_rmse", pose, episode),
        "gps_rmse": (
            metrics.rmse(metrics.ate(pose, episode.gps))
            if episode.gps is not None and np.isfinite(episode.gps).any()
            else None
        ),
        "heading_rmse": metrics.trajectory_metric("heading_rmse", pose, episode),
        "converged_after_s": (
            metrics.convergence_time(ate_err, fr.t) if truth is not None else None
        ),
        "ate_time_above_0_5m": (
            metrics.time_fraction(ate_err > 0.5, fr.t, np.isfinite(ate_err))
            if truth is not None
            else None
        ),
        "nees_mean": float(np.mean(finite_nees)) if finite_nees.size else None,
        "nees_in_bounds": (
            metrics.fraction_in_chi2_bounds(finite_nees, 2) if finite_nees.size else None
        ),
        "nees_steps": int(finite_nees.size) if finite_nees.size else None,
        **scoring.metrics,
        "mean_log_likelihood": float(np.mean(ll)) if ll.size else None,
        **_nis_metrics(fr),
        "mean_log_likelihood_per_row": (float(np.sum(ll) / n_rows) if ll.size and n_rows else None),
        "n_updates": int(fr.updated.sum()),
        "mean_ess": float(np.nanmean(fr.ess)) if is_pf and np.isfinite(fr.ess).any() else None,
        "mean_particle_count": float(np.mean(counts)) if is_pf and counts is not None else None,
        "recoveries": int(fr.recovered.sum()),
        "runtime_s": fr.runtime_s,
        "step_time_mean_ms": float(np.mean(fr.step_time) * 1e3),
        "step_time_max_ms": float(np.max(fr.step_time) * 1e3),
        "n_steps": fr.n_steps,
    }
    steps = pd.DataFrame(
        {
            "t": fr.t,
            "x": pose[:, 0],
            "y": pose[:, 1],
            "yaw": pose[:, 2],
            "path_error": path_err,
            "running_rmse": metrics.running_rmse(path_err),
            "ate_error": ate_err,
            "heading_error": head_err,
            "nees": nees,
            "ess": fr.ess,
            "particle_count": (
                counts if is_pf and counts is not None else np.zeros(fr.n_steps, dtype=np.int64)
            ),
            "resampled": fr.resampled,
            "updated": fr.updated,
            "log_likelihood": fr.log_likelihood,
            **scoring.columns,
            "nis": fr.nis if fr.nis is not None else np.full(fr.n_steps, np.nan),
            "nis_dof": fr.nis_dof if fr.nis_dof is not None else np.zeros(fr.n_steps, int),
            "recovered": fr.recovered,
            "step_time_ms": fr.step_time * 1e3,
        }
    )
    return m, steps


def belief_arrays(
    episode: Episode, fr: FilterResult, pose_indices: tuple[int, int, int] = (0, 1, 2)
) -> dict[str, np.ndarray]:
    """Arrays saved beside the metrics for plots and reports.

    ``means``/``covs`` are the full state; ``pose`` (T, 3) is ``[x, y, yaw]`` read through the
    state space's ``pose_indices`` (also saved), and the belief snapshots are projected on the
    pose: ``snap_particles_k`` (N, 3), or ``snap_mean_k`` (3,) and ``snap_cov_k`` (3, 3).
    """
    idx = list(pose_indices)
    arrays: dict[str, np.ndarray] = {
        "t": fr.t,
        "means": fr.means,
        "covs": fr.covs,
        "pose": fr.means[:, idx],
        "pose_indices": np.asarray(pose_indices, dtype=np.int64),
        "landmarks": episode.scenario.landmarks,
    }
    if episode.scenario.expected_path is not None:
        arrays["expected_path"] = episode.scenario.expected_path
    if episode.truth is not None:
        arrays["truth"] = episode.truth
    if episode.gps is not None:
        arrays["gps"] = episode.gps
    for k, snap in fr.snapshots.items():
        if snap.particles is not None:
            arrays[f"snap_particles_{k:06d}"] = np.asarray(snap.particles)[:, idx]
        elif snap.mean is not None and snap.cov is not None:
            arrays[f"snap_mean_{k:06d}"] = np.asarray(snap.mean)[idx]
            arrays[f"snap_cov_{k:06d}"] = np.asarray(snap.cov)[np.ix_(idx, idx)]
    return arrays


def _progress(n: int, enabled: Any) -> Any:
    show = sys.stderr.isatty() if enabled in (None, "auto") else bool(enabled)
    if not show:
        return None, None
    from tqdm import tqdm

    bar = tqdm(total=n, unit="step", leave=False, mininterval=0.25)
    return bar, (lambda k: bar.update(1))


def _prepare(estimator: Any) -> float:
    """Compile or load an estimator's kernels before timing (``jit_s``, not in ``runtime_s``).

    With numba's cache cold this is the one-off compile of the run's specialisation (some
    seconds to half a minute); a note on stderr says so, so a first run does not look hung.
    """
    if not isinstance(estimator, PathReporting):
        return 0.0
    if estimator.will_compile:
        print(
            "compiling the particle filter's numba kernels (once; cached for later runs)...",
            file=sys.stderr,
            flush=True,
        )
    return float(estimator.prepare())


@dataclass(frozen=True)
class Executed:
    """A finished filter run before anything is written: its result, the episode and the
    filter's raw output (every snapshot, also those the saved result leaves out)."""

    result: RunResult
    episode: Episode
    filter_result: FilterResult


def execute(cfg: dict[str, Any], episode: Episode | None = None) -> Executed:
    """Run one configuration in memory (no files): validate, build, filter, summarize.

    ``episode``: the dataset already built from ``cfg["dataset"]`` (callers that run many
    configurations on one dataset, such as the tuner, build it once)."""
    wiring.validate_config(cfg)  # names, ranges, memory: before any work
    if episode is None:
        episode = wiring.build_dataset(cfg["dataset"])
    estimator = wiring.build_estimator(cfg, episode)
    prior = wiring.build_prior(cfg["start"], episode)
    rng = make_rng(cfg["seed"])
    output = cfg.get("output", {})
    jit_s = _prepare(estimator)
    bar, callback = _progress(episode.n_steps, output.get("progress", "auto"))
    every = int(output.get("snapshot_every", 50))
    anim_every = int(output.get("animation_every", 10)) if output.get("animation") else 0
    if anim_every < 0:
        raise wiring.ConfigError(f"output.animation_every must be >= 1, got {anim_every}")
    snap_every = min(x for x in (every, anim_every) if x > 0) if every or anim_every else 0

    def on_step(k: int) -> None:
        interrupt.check()  # Ctrl-C stops the run even if a library swallowed it
        if callback is not None:
            callback(k)

    try:
        fr = run_filter(
            estimator,
            t=episode.t,
            dt=episode.dt,
            controls=episode.controls,
            measurements=episode.measurements,
            prior=prior,
            rng=rng,
            snapshot_every=snap_every,
            progress=on_step,
        )
    finally:
        if bar is not None:
            bar.close()
    m, steps = summarize(cfg, episode, fr, estimator.state_space.pose_indices)
    m["jit_s"] = jit_s
    m["pf_path"] = (
        ("compiled" if estimator.uses_compiled else "numpy")
        if isinstance(estimator, PathReporting)
        else None
    )
    m.update(version.provenance())
    m["config"] = cfg
    saved = fr
    if snap_every != every:  # the saved belief keeps the snapshots of output.snapshot_every
        last = fr.n_steps - 1
        keep = {k: v for k, v in fr.snapshots.items() if every and (k % every == 0 or k == last)}
        saved = replace(fr, snapshots=keep)
    result = RunResult(
        metrics=m,
        steps=steps,
        arrays=belief_arrays(episode, saved, estimator.state_space.pose_indices),
    )
    return Executed(result, episode, fr)


def run(cfg: dict[str, Any], out_dir: str | Path, *, episode: Episode | None = None) -> RunResult:
    """Run one configuration and write its outputs into ``out_dir``.

    ``episode``: the dataset ``cfg["dataset"]`` describes, already loaded (the runs of a batch
    share it); None loads it.
    """
    out = Path(out_dir)
    t_start = time.perf_counter()
    done = execute(cfg, episode)
    result, m = done.result, done.result.metrics
    output = cfg.get("output", {})
    if output.get("plots", True):
        from eval.plots import plot_error, plot_trajectory

        out.mkdir(parents=True, exist_ok=True)
        plot_trajectory(result, out / "trajectory.png")
        plot_error(result, out / "error.png")
        if output.get("diagnostics", True):
            from eval.diagnostics import DIAGNOSTICS_FILE, write_diagnostics

            write_diagnostics(result, out / DIAGNOSTICS_FILE)
    if output.get("tum", True):
        write_tum_files(result, out)
    if output.get("animation", False):
        from eval.animation import ANIMATION_FILE, write_animation

        out.mkdir(parents=True, exist_ok=True)
        write_animation(done, out / ANIMATION_FILE, every=int(output.get("animation_every", 10)))
    m["wall_s"] = time.perf_counter() - t_start
    interrupt.check()
    save_run(result, out)
    return result


#: The TUM trajectory files a run writes (eval/trajectory.py): the estimate, and the truth.
ESTIMATE_TUM, TRUTH_TUM = "estimate.tum", "truth.tum"


def write_plots(result: RunResult, out_dir: str | Path) -> None:
    """``trajectory.png`` and ``error.png`` of a run into ``out_dir``."""
    from eval.plots import plot_error, plot_trajectory

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plot_trajectory(result, out / "trajectory.png")
    plot_error(result, out / "error.png")


def write_tum_files(result: RunResult, out: Path) -> None:
    """``estimate.tum`` (the scored pose: aligned if ``evaluation.align``) and, where the
    dataset has ground truth, ``truth.tum``, for evo and the TUM benchmark tools."""
    out.mkdir(parents=True, exist_ok=True)
    s = result.steps
    trajectory.write_tum(out / ESTIMATE_TUM, s["t"].to_numpy(), s[["x", "y", "yaw"]].to_numpy())
    truth = result.arrays.get("truth")
    if truth is not None and np.isfinite(truth).any():
        trajectory.write_tum(out / TRUTH_TUM, result.arrays["t"], truth)


def format_summary(m: dict[str, Any], out_dir: str | Path) -> str:
    """The short summary the CLI prints."""
    what = m["estimator"]
    if m.get("particles"):
        settings = [f"{m['particles']} particles", m.get("resampler"), m.get("extractor")]
        what += f" ({', '.join(str(s) for s in settings if s)})"
    ate = "n/a (no ground truth)" if m["ate_rmse"] is None else f"{m['ate_rmse']:.4f} m"
    path = "n/a (no expected path)" if m["path_rmse"] is None else f"{m['path_rmse']:.4f} m"
    if m.get("heading_rmse") is not None:
        ate += f" | heading RMSE {m['heading_rmse']:.4f} rad"
    return (
        f"{what}, {m['start']} start, seed {m['seed']} on {m['dataset']} ({m['n_steps']} steps)\n"
        f"  path RMSE {path} | ATE RMSE {ate} | "
        f"filter time {m['runtime_s']:.2f} s\n"
        f"  outputs: {out_dir}"
    )
