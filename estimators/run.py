"""The one filtering loop: drive an estimator through an episode's steps.

Recommended import: ``from estimators.run import run_filter, FilterResult``.

``run_filter`` knows nothing of files or configs: it takes the arrays of an episode (times,
controls, measurement rows), an :class:`~estimators.base.Estimator`, a prior and a generator,
and returns a typed :class:`FilterResult`. Missed measurements (rows with NaN) are dropped before
the estimator sees them, so every estimator skips the update the same way.

An :class:`~estimators.base.EpisodeRunner` (the compiled particle filter) runs all steps in a
few calls instead of one Python call per step; it returns the same per-step arrays, or
``None`` to fall back to the step loop.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from estimators.base import EpisodeRunner, Estimator, FloatArray, Prior, Snapshot


@dataclass(frozen=True, kw_only=True)
class FilterResult:
    """Per-step outputs of one run (``T`` steps, state dimension ``d``)."""

    t: FloatArray  #: (T,) s
    means: FloatArray  #: (T, d) estimates
    covs: FloatArray  #: (T, d, d); NaN where the estimator gives none
    ess: FloatArray  #: (T,) effective sample size before resampling (NaN for KFs)
    resampled: np.ndarray  #: (T,) bool
    updated: np.ndarray  #: (T,) bool: a measurement update happened
    log_likelihood: FloatArray  #: (T,) predictive log-likelihood of the step's measurement
    recovered: np.ndarray  #: (T,) bool: a degenerate belief was repaired on this step
    step_time: FloatArray  #: (T,) s of estimator time per step
    snapshots: dict[int, Snapshot] = field(default_factory=dict)  #: step -> belief for plots
    runtime_s: float = 0.0  #: total estimator time (s), excluding set-up and I/O
    nis: FloatArray | None = None  #: (T,) NIS of the step's update (NaN: none / not a KF)
    nis_dof: np.ndarray | None = None  #: (T,) int degrees of freedom of ``nis``
    #: (T,) int particles after each step (0: not a particle filter); ``None`` when the
    #: estimator ran its whole-episode path (a fixed count).
    particle_count: np.ndarray | None = None

    @property
    def n_steps(self) -> int:
        return int(self.t.shape[0])


def clean_rows(rows: FloatArray) -> FloatArray:
    """Drop measurement rows with a NaN (a missed detection)."""
    r = np.asarray(rows, dtype=np.float64)
    if r.size == 0:
        return r.reshape(0, r.shape[-1] if r.ndim == 2 else 0)
    r = np.atleast_2d(r)
    keep = np.all(np.isfinite(r), axis=1)
    return r if keep.all() else r[keep]


def clean_all_rows(measurements: Sequence[FloatArray]) -> list[FloatArray]:
    """:func:`clean_rows` of every step's rows.

    Checked in one pass over the rows stacked together where every step holds a 2-D float
    array of the same width (what the datasets give): a step's rows are then passed on as they
    are unless one of them has a NaN.
    """
    arrays = list(measurements)
    widths = {m.shape[1] for m in arrays if isinstance(m, np.ndarray) and m.ndim == 2}
    plain = len(widths) == 1 and all(
        isinstance(m, np.ndarray) and m.ndim == 2 and m.dtype == np.float64 for m in arrays
    )
    if not plain or not arrays:
        return [clean_rows(m) for m in arrays]
    stacked = np.concatenate(arrays, axis=0)
    bad = ~np.all(np.isfinite(stacked), axis=1)
    if not bad.any():
        return arrays
    ends = np.cumsum([len(m) for m in arrays])
    dirty = set(np.searchsorted(ends, np.flatnonzero(bad), side="right").tolist())
    return [clean_rows(m) if k in dirty else m for k, m in enumerate(arrays)]


def run_filter(
    estimator: Estimator,
    *,
    t: FloatArray,
    dt: FloatArray,
    controls: Sequence[FloatArray] | FloatArray,
    measurements: Sequence[FloatArray],
    prior: Prior,
    rng: np.random.Generator,
    snapshot_every: int = 50,
    progress: Callable[[int], None] | None = None,
    whole_episode: bool = True,
) -> FilterResult:
    """Run ``estimator`` over the steps; snapshot the belief every ``snapshot_every`` steps.

    ``whole_episode=False`` forces one ``step`` call per step even where the estimator has a
    whole-episode fast path (the results are the same; tests compare the two).
    """
    n = len(t)
    d = estimator.state_space.dim
    means = np.full((n, d), np.nan)
    covs = np.full((n, d, d), np.nan)
    ess = np.full(n, np.nan)
    log_lik = np.full(n, np.nan)
    step_time = np.zeros(n)
    resampled = np.zeros(n, dtype=bool)
    updated = np.zeros(n, dtype=bool)
    recovered = np.zeros(n, dtype=bool)
    nis = np.full(n, np.nan)
    nis_dof = np.zeros(n, dtype=np.int64)
    particle_count = np.zeros(n, dtype=np.int64)
    snapshots: dict[int, Snapshot] = {}
    rows = clean_all_rows(measurements)
    start = time.perf_counter()
    estimator.reset(prior, rng)
    step_time[0] = time.perf_counter() - start
    episode = (
        estimator.run_episode(
            dt=dt, controls=controls, rows=rows, snapshot_every=snapshot_every, progress=progress
        )
        if whole_episode and isinstance(estimator, EpisodeRunner)
        else None
    )
    if episode is not None:
        means, covs, ess = episode.means, episode.covs, episode.ess
        log_lik = episode.log_likelihood
        resampled, updated, recovered = episode.resampled, episode.updated, episode.recovered
        step_time += episode.step_time
        snapshots = episode.snapshots
    for k in range(n if episode is None else 0):
        t0 = time.perf_counter()
        out = estimator.step(float(dt[k]), controls[k], rows[k])
        step_time[k] += time.perf_counter() - t0
        means[k] = out.mean
        if out.cov is not None:
            covs[k] = out.cov
        ess[k] = out.ess
        log_lik[k] = out.log_likelihood
        resampled[k] = out.resampled
        updated[k] = out.updated
        recovered[k] = out.recovered
        nis[k] = getattr(out, "nis", np.nan)
        nis_dof[k] = getattr(out, "nis_dof", 0)
        particle_count[k] = getattr(out, "particle_count", 0)
        if snapshot_every > 0 and (k % snapshot_every == 0 or k == n - 1):
            snapshots[k] = estimator.snapshot()
        if progress is not None:
            progress(k)
    return FilterResult(
        t=np.asarray(t, dtype=np.float64),
        means=means,
        covs=covs,
        ess=ess,
        resampled=resampled,
        updated=updated,
        log_likelihood=log_lik,
        recovered=recovered,
        step_time=step_time,
        snapshots=snapshots,
        runtime_s=float(step_time.sum()),
        nis=nis,
        nis_dof=nis_dof,
        particle_count=particle_count if episode is None else episode.particle_count,
    )
