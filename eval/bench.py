"""``python -m eval.bench``: this project's PF (compiled and numpy paths) beside its peers.

The scenario is the seed scenario of the report on the bundled default dataset (1010 steps,
ground truth): seed motion and measurement models, unknown start (uniform over the expected
path's box plus 1 m), systematic resampling after every update, weighted-mean estimate. Every
implementation runs exactly that filter:

* ``compiled``: :func:`estimators.compiled.make_particle_filter` with ``compiled=true`` (the
  numba engine, whole-episode fast path of :func:`~estimators.run.run_filter`);
* ``numpy``: the same with ``compiled=false`` (the baseline of the ratio column);
* ``filterpy``: a plain numpy loop over our numpy models with
  ``filterpy.monte_carlo.systematic_resample``;
* ``pfilter``: ``pfilter.ParticleFilter`` (its own systematic resampler, linear weights);
* ``particles``: Chopin's ``particles`` bootstrap SMC (a ``FeynmanKac`` model over our numpy
  models, ``resampling="systematic"``, ``ESSrmin=1``).

Peers that are not installed are skipped (``pip install -e '.[bench]'``).

Timing: one process; the (implementation, N) runs are interleaved within each repeat, and the
table gives the median and min-max over repeats of particle-steps per second of *filter time*
(:attr:`FilterResult.runtime_s` or the peer's loop, excluding set-up and I/O). The JIT
warm-up (numba compile, or loading its on-disk cache; the serial engine, and the parallel one
when a size uses it) is timed separately and excluded. A run
whose probe says it would take longer than ``--max-run-seconds`` runs only the first steps
(the ``steps`` column; its ATE is then over those steps). Peak RSS is measured per
configuration in a fresh child process (``VmHWM`` of ``/proc/self/status`` after one run of
at most 20 steps: the arrays are all allocated by then; the RSS of such a child before its run,
imports and JIT cache loaded, is printed below the table).

Below the table: the whole 1000-particle run of the compiled PF with fast subtractive clustering
(the ``compiled-subtractive`` CSV row; the same filter with the weighted mean, timed in the same
loop, beside it), the per-call time of every extractor on a 1000-particle cloud (numpy, and the
compiled fast subtractive clustering, :func:`estimators.compiled.subtractive.pick`) and the
per-step time of the EKF/UKF.

Then the presets' models (``--presets``, the ``scenario`` column of the CSV): the PF of
``experiment=speed_lidar``, of ``experiment=lab3_ekf`` (with ``measurement.sigma=0.1``) and of
``experiment=mrclam dataset.robot=1``, each built from the composed config, compiled and numpy
path interleaved in the same run, with the CPU time of each run beside its wall time. The
presets' PF robustness techniques (``pf`` block) are turned off here, so the rows measure the
models (``python -m eval.bench_techniques`` times the techniques on the compiled path).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# Single-threaded BLAS for every implementation (unless you set it): OpenBLAS's helper threads
# spin for a while after each call, and after a peer's run they took the second core from the
# next run's threads. Measured at N = 1e5 (`--sizes 1e5 --max-run-seconds 4 --no-rss`), every
# implementation was as fast or faster with it: compiled 73.0 vs 61.2 M particle-steps/s,
# numpy 5.41 vs 4.94, particles 8.45 vs 7.78, filterpy 2.58 vs 2.37, pfilter 1.94 vs 1.88.
# (Set before numpy is imported; `python -m eval.bench` imports nothing that loads it first.)
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np

from datasets import DEFAULT_DATASET
from datasets.csv_format import load_csv
from datasets.types import Episode
from estimators import extraction, resampling
from estimators.base import PathReporting, Prior
from estimators.compiled import make_particle_filter
from estimators.particle_filter import ParticleFilter
from estimators.run import clean_rows, run_filter
from estimators.weights import normalize
from eval import metrics, wiring
from eval.cliargs import ArgumentParser
from models.base import MeasurementModel, MotionModel
from models.frames import global_to_lidar
from models.measurement import SeedPylonMeasurement
from models.motion import SeedMotion

IMPLEMENTATIONS = ("compiled", "numpy", "filterpy", "pfilter", "particles")
SIZES = (1_000, 10_000, 100_000, 1_000_000)
CSV_COLUMNS = (
    "implementation",
    "particles",
    "steps",
    "repeats",
    "rate_median",
    "rate_min",
    "rate_max",
    "ratio_to_numpy",
    "filter_s_median",
    "whole_run_s",
    "peak_rss_mb",
    "ate_m",
    "note",
    "scenario",
    "cpu_s_median",
)

#: The presets whose PF the benchmark times (``--presets``): their overrides of
#: ``python -m eval``, with the ``pf`` block's techniques off (the rows measure the models).
TECHNIQUES_OFF = (
    "pf.regularisation.enabled=false",
    "pf.proposal.enabled=false",
    "pf.tempering.enabled=false",
    "pf.kld.enabled=false",
    "pf.resetting.init_fraction=0",
    "pf.resetting.reset=false",
)
PRESETS: dict[str, tuple[str, ...]] = {
    "speed_lidar": ("experiment=speed_lidar", "estimator=pf"),
    "lab3": ("experiment=lab3_ekf", "estimator=pf", "measurement.sigma=0.1"),
    "mrclam": ("experiment=mrclam", "dataset.robot=1"),
}
PRESET_SIZES = (1_000, 100_000)


@dataclass(frozen=True)
class Scenario:
    """The seed scenario's episode, models and prior (shared by every implementation)."""

    episode: Episode
    motion: MotionModel
    measurement: MeasurementModel
    landmark: np.ndarray
    sigma: float
    prior: Prior
    rows: list[np.ndarray]
    truth: np.ndarray

    @property
    def n_steps(self) -> int:
        return self.episode.n_steps


def seed_scenario() -> Scenario:
    ep = load_csv(DEFAULT_DATASET)
    cfg: dict[str, Any] = {
        "estimator": {"name": "pf", "compiled": False},
        "motion": {"name": "seed", "sigma_yaw": 0.024, "mean_speed": None},
        "measurement": {"name": "seed", "sigma": 0.1, "landmark": None},
        "particles": 10,
        "resample_threshold": None,
        "resampler": {"name": "systematic"},
        "extractor": {"name": "mean"},
    }
    pf = wiring.build_estimator(cfg, ep)
    assert isinstance(pf, ParticleFilter)
    assert isinstance(pf.motion, SeedMotion)
    assert isinstance(pf.measurement, SeedPylonMeasurement)
    assert ep.truth is not None
    return Scenario(
        episode=ep,
        motion=pf.motion,
        measurement=pf.measurement,
        landmark=np.asarray(pf.measurement.landmark, dtype=np.float64),
        sigma=float(pf.measurement.sigma),
        prior=wiring.build_prior({"kind": "unknown"}, ep),
        rows=[clean_rows(m) for m in ep.measurements],
        truth=np.asarray(ep.truth),
    )


def ate(means: np.ndarray, truth: np.ndarray) -> float:
    """ATE RMSE of the first ``len(means)`` steps (a benchmark may run fewer than all)."""
    return metrics.rmse(metrics.ate(means, truth[: len(means)]))


# -- the implementations: (scenario, N, seed, steps) -> (means (steps, >=2), filter seconds) ---

Runner = Callable[[Scenario, int, int, int], tuple[np.ndarray, float]]


def _ours(compiled: bool, extractor: extraction.Extractor = extraction.mean) -> Runner:
    """This project's PF on the scenario (systematic resampling, ``extractor``)."""

    def run(sc: Scenario, n: int, seed: int, steps: int) -> tuple[np.ndarray, float]:
        pf = make_particle_filter(
            motion=sc.motion,
            measurement=sc.measurement,
            num_particles=n,
            resampler=resampling.systematic,
            extractor=extractor,
            compiled=compiled,
        )
        ep = sc.episode
        fr = run_filter(
            pf,
            t=ep.t[:steps],
            dt=ep.dt[:steps],
            controls=ep.controls[:steps],
            measurements=ep.measurements[:steps],
            prior=sc.prior,
            rng=np.random.default_rng(seed),
            snapshot_every=0,
        )
        return fr.means, fr.runtime_s

    return run


def run_filterpy(sc: Scenario, n: int, seed: int, steps: int) -> tuple[np.ndarray, float]:
    from filterpy.monte_carlo import systematic_resample

    rng = np.random.default_rng(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002 - filterpy's resampler draws from the global RNG
    ep, mot, meas, space = sc.episode, sc.motion, sc.measurement, sc.motion.state_space
    means = np.empty((steps, 3))
    t0 = time.perf_counter()
    x = sc.prior.sample_poses(n, rng)
    lw = np.full(n, -np.log(n))
    for k in range(steps):
        x = mot.sample(x, ep.controls[k], float(ep.dt[k]), rng)
        rows = sc.rows[k]
        updated = False
        if len(rows):
            w, lse = normalize(lw + meas.log_likelihood(rows, x))
            updated = bool(np.isfinite(lse))
            if not updated:
                w, _ = normalize(lw)
        else:
            w, _ = normalize(lw)
        means[k] = space.weighted_mean(x, w)
        if updated:
            x = x[systematic_resample(w)]
            lw = np.full(n, -np.log(n))
        else:
            lw = np.log(np.maximum(w, np.finfo(float).tiny))
    return means, time.perf_counter() - t0


def run_pfilter(sc: Scenario, n: int, seed: int, steps: int) -> tuple[np.ndarray, float]:
    import pfilter

    rng = np.random.default_rng(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002 - pfilter draws from the global RNG
    ep, mot = sc.episode, sc.motion
    lm = sc.landmark
    inv2var = 0.5 / sc.sigma**2

    def dynamics(x: np.ndarray, control: np.ndarray, dt: float, **_: Any) -> np.ndarray:
        return mot.sample(x, control, dt, rng)

    def observe(x: np.ndarray, **_: Any) -> np.ndarray:
        # The expected lidar reading; |z - h| in the lidar frame equals the global-frame
        # residual of our model (the frames differ by a rotation), so the likelihood is ours.
        return global_to_lidar(lm[None, :] - x[:, :2], x[:, 2])

    def weight(hyp: np.ndarray, obs: np.ndarray, **_: Any) -> np.ndarray:
        d2 = np.sum((hyp - obs) ** 2, axis=1)
        return np.exp(-d2 * inv2var)

    means = np.empty((steps, 3))
    t0 = time.perf_counter()
    pf = pfilter.ParticleFilter(
        prior_fn=lambda m: sc.prior.sample_poses(m, rng),
        observe_fn=observe,
        n_particles=n,
        dynamics_fn=dynamics,
        noise_fn=lambda x, **_: x,
        weight_fn=weight,
        resample_fn=pfilter.systematic_resample,
        n_eff_threshold=1.0,
    )
    with np.errstate(all="ignore"):  # pfilter's weight entropy takes log(0)
        for k in range(steps):
            rows = sc.rows[k]
            obs = rows[0, :2] if len(rows) else None
            pf.update(obs, control=ep.controls[k], dt=float(ep.dt[k]))
            means[k] = pf.mean_state
    return means, time.perf_counter() - t0


def run_particles(sc: Scenario, n: int, seed: int, steps: int) -> tuple[np.ndarray, float]:
    import particles

    rng = np.random.default_rng(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002 - particles resamples with the global RNG
    ep, mot, meas = sc.episode, sc.motion, sc.measurement
    first = mot.sample(sc.prior.sample_poses(n, rng), ep.controls[0], float(ep.dt[0]), rng)

    class SeedFK(particles.FeynmanKac):
        def M0(self, m: int) -> np.ndarray:
            return first

        def M(self, t: int, xp: np.ndarray) -> np.ndarray:
            return mot.sample(xp, ep.controls[t], float(ep.dt[t]), rng)

        def logG(self, t: int, xp: np.ndarray, x: np.ndarray) -> np.ndarray:
            rows = sc.rows[t]
            return meas.log_likelihood(rows, x) if len(rows) else np.zeros(len(x))

    means = np.empty((steps, 3))
    t0 = time.perf_counter()
    alg = particles.SMC(
        fk=SeedFK(T=steps),
        N=n,
        resampling="systematic",
        ESSrmin=1.0,
        store_history=False,
        collect=None,
        verbose=False,
    )
    for k, _ in enumerate(alg):
        means[k, :2] = alg.W @ alg.X[:, :2]
        means[k, 2] = np.arctan2(alg.W @ np.sin(alg.X[:, 2]), alg.W @ np.cos(alg.X[:, 2]))
    return means, time.perf_counter() - t0


RUNNERS: dict[str, Runner] = {
    "compiled": _ours(True),
    "numpy": _ours(False),
    "filterpy": run_filterpy,
    "pfilter": run_pfilter,
    "particles": run_particles,
}


def available(name: str) -> str | None:
    """``None`` if implementation ``name`` can run here, else why not."""
    module = {"filterpy": "filterpy", "pfilter": "pfilter", "particles": "particles"}.get(name)
    if module is None:
        return None
    try:
        __import__(module)
    except Exception as exc:  # an ImportError, or a peer broken by the installed numpy
        return f"not installed or broken ({type(exc).__name__}: {exc})".splitlines()[0]
    return None


def jit_warmup(sc: Scenario, sizes: tuple[int, ...] = ()) -> float:
    """Seconds to compile (cold) or load from the cache (warm) the compiled kernels: the
    serial engine with every extractor, and the parallel one (from
    :data:`estimators.compiled.step.PARALLEL_MIN` particles on, a kernel of its own) if a size
    in ``sizes`` uses it. Without the parallel warm-up its cache load fell into the first
    timed call at N = 1e5, the probe that sizes the runs, so the probe overstated the step
    time and the runs were cut to 20 steps (whose rate then carries the reset)."""
    from estimators.compiled.step import PARALLEL_MIN

    t0 = time.perf_counter()
    for extractor in (extraction.mean, extraction.max_weight, extraction.subtractive):
        _ours(True, extractor)(sc, 64, 0, 3)
    if any(n >= PARALLEL_MIN for n in sizes):
        _ours(True)(sc, PARALLEL_MIN, 0, 3)
    return time.perf_counter() - t0


# -- peak RSS in a child process ----------------------------------------------------------------


def peak_rss_mb() -> float:
    """This process's peak resident set (MB): ``VmHWM`` of /proc/self/status where it exists
    (``ru_maxrss`` survives fork + exec on Linux, so a child would report its parent's peak)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _child(name: str, n: int, steps: int, seed: int) -> None:
    sc = seed_scenario()
    if name == "compiled":
        jit_warmup(sc, (n,))
    else:
        RUNNERS[name](sc, 16, seed, 2)  # import the peer before the baseline
    base = peak_rss_mb()
    _, seconds = RUNNERS[name](sc, n, seed, steps)
    print(json.dumps({"peak_rss_mb": peak_rss_mb(), "baseline_mb": base, "seconds": seconds}))


def child_rss(name: str, n: int, steps: int, seed: int) -> dict[str, float]:
    cmd = [sys.executable, "-m", "eval.bench", "--child", name, str(n), str(steps), str(seed)]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        return {"peak_rss_mb": float("nan"), "baseline_mb": float("nan")}
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


# -- extraction and other estimators, per step -------------------------------------------------


def time_per_call(fn: Callable[[], object], min_seconds: float = 0.2) -> float:
    fn()
    reps = 0
    t0 = time.perf_counter()
    while True:
        fn()
        reps += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= min_seconds:
            return elapsed / reps


def extractor_table(n: int = 1000) -> list[tuple[str, float]]:
    """Per-call time of every registered extractor on an ``n``-particle cloud (s), numpy, and
    of the compiled fast subtractive clustering (``subtractive (compiled)``: the kernel the
    compiled PF calls, on the same cloud, without Python-side conversions)."""
    from estimators.compiled import subtractive

    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.normal(5, 0.3, n), rng.normal(-5, 0.3, n), rng.normal(0, 0.05, n)])
    w = rng.dirichlet(np.ones(n))
    space = SeedMotion(mean_speed=0.4).state_space
    out = [
        (name, time_per_call(lambda f=fn: f(pts, w, space)))  # type: ignore[misc]
        for name, fn in sorted(extraction.EXTRACTORS.items())
    ]
    x, y = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
    r, m = extraction.DEFAULT_RADIUS, extraction.DEFAULT_CANDIDATES
    pick = subtractive.pick
    got = int(pick(x, y, w, r, m))
    if not np.array_equal(pts[got], extraction.subtractive(pts, w, space)):  # pragma: no cover
        print("  warning: compiled and numpy subtractive picked different particles")
    out.append(("subtractive (compiled)", time_per_call(lambda: pick(x, y, w, r, m))))
    return out


def subtractive_runs(sc: Scenario, repeats: int, n: int = 1000) -> dict[str, list[float]]:
    """Filter seconds of whole compiled runs with fast subtractive clustering and, in the same
    interleaved loop, with the weighted mean and with max-weight
    (``{"subtractive": [...], "mean": [...], "max_weight": [...]}``), and the ATE of each
    subtractive run (``"ate"``)."""
    out: dict[str, list[float]] = {"subtractive": [], "mean": [], "max_weight": [], "ate": []}
    extractors = (
        ("subtractive", extraction.subtractive),
        ("mean", extraction.mean),
        ("max_weight", extraction.max_weight),
    )
    for rep in range(repeats):
        for name, extractor in extractors:
            means, sec = _ours(True, extractor)(sc, n, rep, sc.n_steps)
            out[name].append(sec)
            if name == "subtractive":
                out["ate"].append(ate(means, sc.truth))
    return out


def estimator_table(sc: Scenario) -> list[tuple[str, float]]:
    """Per-step filter time of every registered non-particle estimator (s), seed scenario."""
    out = []
    base: dict[str, Any] = {
        "motion": {"name": "seed", "sigma_yaw": 0.024, "mean_speed": None},
        "measurement": {"name": "seed", "sigma": 0.1, "landmark": None},
        "particles": 10,
        "resample_threshold": None,
        "resampler": {"name": "systematic"},
        "extractor": {"name": "mean"},
    }
    for name in sorted(set(wiring.ESTIMATORS) - wiring.PARTICLE_ESTIMATORS):
        try:
            est = wiring.build_estimator({**base, "estimator": {"name": name}}, sc.episode)
        except Exception as exc:  # pragma: no cover - depends on what has landed
            print(f"  {name}: could not build ({exc})")
            continue
        ep = sc.episode
        fr = run_filter(
            est,
            t=ep.t,
            dt=ep.dt,
            controls=ep.controls,
            measurements=ep.measurements,
            prior=wiring.build_prior({"kind": "known"}, ep),
            rng=np.random.default_rng(0),
            snapshot_every=0,
        )
        out.append((name, fr.runtime_s / ep.n_steps))
    return out


# -- the presets' models -------------------------------------------------------------------------


@dataclass(frozen=True)
class Preset:
    """A preset's composed config (techniques off), its episode and prior."""

    name: str
    cfg: dict[str, Any]
    episode: Episode
    prior: Prior

    def run(self, compiled: bool, n: int, seed: int, steps: int) -> tuple[float, float, float]:
        """One run: ``(filter seconds, CPU seconds of the run, ATE RMSE over its steps)``."""
        est = wiring.build_estimator(
            {
                **self.cfg,
                "particles": n,
                "estimator": {**self.cfg["estimator"], "compiled": compiled},
            },
            self.episode,
        )
        if isinstance(est, PathReporting):
            est.prepare()
        ep = self.episode
        c0 = time.process_time()
        fr = run_filter(
            est,
            t=ep.t[:steps],
            dt=ep.dt[:steps],
            controls=ep.controls[:steps],
            measurements=ep.measurements[:steps],
            prior=self.prior,
            rng=np.random.default_rng(seed),
            snapshot_every=0,
        )
        cpu = time.process_time() - c0
        assert ep.truth is not None
        pose = fr.means[:, list(est.state_space.pose_indices)]
        return fr.runtime_s, cpu, ate(pose, np.asarray(ep.truth))


def load_preset(name: str) -> Preset:
    from eval.robustness import compose

    cfg = compose([*PRESETS[name], *TECHNIQUES_OFF, "output.plots=false"])
    ep = wiring.build_dataset(dict(cfg["dataset"]))
    return Preset(name=name, cfg=cfg, episode=ep, prior=wiring.build_prior(cfg["start"], ep))


def _preset_child(name: str, compiled: bool, n: int, steps: int) -> None:
    pr = load_preset(name)
    pr.run(compiled, 64, 0, 3)  # imports, JIT cache
    base = peak_rss_mb()
    pr.run(compiled, n, 0, steps)
    print(json.dumps({"peak_rss_mb": peak_rss_mb(), "baseline_mb": base}))


def preset_rows(
    names: tuple[str, ...], sizes: tuple[int, ...], repeats: int, max_run_seconds: float, rss: bool
) -> list[dict[str, Any]]:
    """The presets' PF rows: compiled and numpy interleaved per repeat (see the module)."""
    from estimators.compiled.step import PARALLEL_MIN

    rows: list[dict[str, Any]] = []
    for name in names:
        pr = load_preset(name)
        T = pr.episode.n_steps
        t0 = time.perf_counter()
        pr.run(True, 64, 0, 3)
        if any(n >= PARALLEL_MIN for n in sizes):  # the parallel engine (see jit_warmup)
            pr.run(True, PARALLEL_MIN, 0, 3)
        print(f"{name}: {T} steps; JIT warm-up {time.perf_counter() - t0:.2f} s", flush=True)
        steps: dict[tuple[bool, int], int] = {}
        for n in sizes:
            for compiled in (True, False):
                probe = min(T, 20 if n < 100_000 else 4)
                sec = pr.run(compiled, n, 99, probe)[0]
                steps[compiled, n] = int(min(T, max(20, max_run_seconds / max(sec / probe, 1e-9))))
        runs: dict[tuple[bool, int], list[tuple[float, float, float]]] = {k: [] for k in steps}
        for rep in range(repeats):
            for n in sizes:
                for compiled in (True, False):
                    runs[compiled, n].append(pr.run(compiled, n, rep, steps[compiled, n]))
        for n in sizes:
            base = statistics.median(n * steps[False, n] / r[0] for r in runs[False, n])
            for compiled in (True, False):
                k = steps[compiled, n]
                rates = [n * k / r[0] for r in runs[compiled, n]]
                med = statistics.median(rates)
                mem: dict[str, float] = {}
                if rss:
                    cmd = [sys.executable, "-m", "eval.bench", "--preset-child", name,
                           str(int(compiled)), str(n), str(min(k, 20))]  # fmt: skip
                    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
                    if proc.returncode == 0:
                        mem = dict(json.loads(proc.stdout.strip().splitlines()[-1]))
                rows.append(
                    {
                        "implementation": "compiled" if compiled else "numpy",
                        "particles": n,
                        "steps": k,
                        "repeats": repeats,
                        "rate_median": med,
                        "rate_min": min(rates),
                        "rate_max": max(rates),
                        "ratio_to_numpy": med / base,
                        "filter_s_median": statistics.median(r[0] for r in runs[compiled, n]),
                        "whole_run_s": n * T / med,
                        "peak_rss_mb": mem.get("peak_rss_mb", float("nan")),
                        "ate_m": statistics.median(r[2] for r in runs[compiled, n]),
                        "note": "" if k == T else f"first {k} of {T} steps (time limit)",
                        "scenario": name,
                        "cpu_s_median": statistics.median(r[1] for r in runs[compiled, n]),
                    }
                )
    return rows


def preset_lines(rows: list[dict[str, Any]]) -> list[str]:
    """The presets' rows as Markdown lines."""
    out = [
        "| preset | path | N | steps | particle-steps/s (median, min-max) | vs numpy "
        "| filter time | CPU time | peak RSS | ATE |",
        "|---|---|---:|---:|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        rss = f"{r['peak_rss_mb']:.0f} MB" if np.isfinite(r["peak_rss_mb"]) else "-"
        out.append(
            f"| {r['scenario']} | {r['implementation']} | {r['particles']:,} | {r['steps']} "
            f"| {fmt_rate(r['rate_median'])} ({r['rate_min'] / 1e6:.2f}-"
            f"{r['rate_max'] / 1e6:.2f}) | {r['ratio_to_numpy']:.2f}x "
            f"| {r['filter_s_median']:.3g} s | {r['cpu_s_median']:.3g} s | {rss} "
            f"| {r['ate_m']:.3f} m |"
        )
    return out


# -- the benchmark ------------------------------------------------------------------------------


def _busy(seconds: float) -> None:
    """Keep a core busy for ``seconds``: after the pause, the CPU (or the hypervisor's vCPU)
    is back at full speed before a timed run starts (a 30 ms run right after a 0.3 s sleep
    measured up to 1.7x slower)."""
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def fmt_rate(r: float) -> str:
    return f"{r / 1e6:.2f} M/s" if np.isfinite(r) else "-"


def bench(
    sizes: tuple[int, ...],
    impls: tuple[str, ...],
    repeats: int,
    max_run_seconds: float,
    out_csv: Path,
    rss: bool,
    pause: float = 0.3,
    presets: tuple[str, ...] = (),
    preset_sizes: tuple[int, ...] = PRESET_SIZES,
) -> list[dict[str, Any]]:
    """The interleaved runs; ``pause`` seconds of idling before each timed run let other
    implementations' helper threads (OpenBLAS spins for a while after each call) go to sleep
    before the next run, whose threads would otherwise share the cores with them; 50 ms of
    busy work then brings the core back to full speed."""
    sc = seed_scenario()
    T = sc.n_steps
    skipped = {name: why for name in impls if (why := available(name)) is not None}
    run_impls = [name for name in impls if name not in skipped]
    for name, why in skipped.items():
        print(f"skipping {name}: {why}")
    jit_s = jit_warmup(sc, sizes) if "compiled" in run_impls else float("nan")
    import numba

    print(
        f"scenario: {sc.episode.name}, {T} steps, seed models, unknown start, systematic "
        f"resampling after every update, weighted mean; numba threads {numba.get_num_threads()}"
    )
    print(f"JIT warm-up (compile or cache load; excluded from rates): {jit_s:.2f} s")
    for name in run_impls:  # imports and first-call costs stay out of the probes
        RUNNERS[name](sc, 100, 98, 5)
    # Probe: a few steps per configuration, to size the runs.
    steps: dict[tuple[str, int], int] = {}
    for n in sizes:
        for name in run_impls:
            probe = min(T, 20 if n < 100_000 else 4)
            _, sec = RUNNERS[name](sc, n, 99, probe)
            per_step = max(sec / probe, 1e-9)
            steps[name, n] = int(min(T, max(20, max_run_seconds / per_step)))
    rates: dict[tuple[str, int], list[float]] = {key: [] for key in steps}
    secs: dict[tuple[str, int], list[float]] = {key: [] for key in steps}
    ates: dict[tuple[str, int], list[float]] = {key: [] for key in steps}
    for rep in range(repeats):
        for n in sizes:
            for name in run_impls:
                k = steps[name, n]
                if pause > 0:
                    time.sleep(pause)
                    _busy(0.05)
                means, sec = RUNNERS[name](sc, n, rep, k)
                rates[name, n].append(n * k / sec)
                secs[name, n].append(sec)
                ates[name, n].append(ate(means, sc.truth))
        print(f"  repeat {rep + 1}/{repeats} done", flush=True)
    rows: list[dict[str, Any]] = []
    baselines: dict[str, float] = {}
    for n in sizes:
        base_rate = statistics.median(rates["numpy", n]) if ("numpy", n) in rates else float("nan")
        for name in run_impls:
            key = (name, n)
            med = statistics.median(rates[key])
            mem = child_rss(name, n, min(steps[key], 20), 0) if rss else {}
            if name in ("numpy", "compiled"):
                baselines[name] = mem.get("baseline_mb", float("nan"))
            k = steps[key]
            rows.append(
                {
                    "implementation": name,
                    "particles": n,
                    "steps": k,
                    "repeats": repeats,
                    "rate_median": med,
                    "rate_min": min(rates[key]),
                    "rate_max": max(rates[key]),
                    "ratio_to_numpy": med / base_rate,
                    "filter_s_median": statistics.median(secs[key]),
                    "whole_run_s": n * T / med,
                    "peak_rss_mb": mem.get("peak_rss_mb", float("nan")),
                    "ate_m": statistics.median(ates[key]),
                    "note": "" if k == T else f"first {k} of {T} steps (time limit)",
                    "scenario": "seed",
                    "cpu_s_median": float("nan"),
                }
            )
    print_table(rows)
    for name, mb in baselines.items():
        print(f"RSS of a {name} child before its run (imports, JIT cache loaded): {mb:.0f} MB")
    sub: dict[str, list[float]] = {}
    if "compiled" in run_impls:
        sub = subtractive_runs(sc, max(repeats, 5))
        med, med_mean = statistics.median(sub["subtractive"]), statistics.median(sub["mean"])
        print(
            f"\nwhole 1000-particle run ({T} steps), compiled, fast subtractive clustering: "
            f"{med * 1e3:.1f} ms (median of {len(sub['subtractive'])}, "
            f"{min(sub['subtractive']) * 1e3:.1f}-{max(sub['subtractive']) * 1e3:.1f}); "
            f"the same filter with the weighted mean: {med_mean * 1e3:.1f} ms, with max-weight: "
            f"{statistics.median(sub['max_weight']) * 1e3:.1f} ms "
            f"({min(sub['max_weight']) * 1e3:.1f}-{max(sub['max_weight']) * 1e3:.1f}); "
            f"ATE {statistics.median(sub['ate']):.3f} m"
        )
    print("\nper-call extraction time, 1000 particles (numpy, and the compiled subtractive):")
    for name, sec in extractor_table():
        print(f"  {name:>22}: {sec * 1e6:9.1f} µs")
    others = estimator_table(sc)
    print("per-step time of the Kalman-type estimators (seed scenario):")
    if not others:
        print("  (none registered on this branch)")
    for name, sec in others:
        print(f"  {name:>12}: {sec * 1e6:9.1f} µs/step")
    extra = preset_rows(presets, preset_sizes, repeats, max_run_seconds, rss) if presets else []
    if extra:
        print("\nthe presets' PF, compiled and numpy path in the same run (techniques off):")
        print("\n".join(preset_lines(extra)))
    rows = rows + extra
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    with out_csv.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        for r in rows:
            writer.writerow(r)
        if sub:
            med = statistics.median(sub["subtractive"])
            sub_rates = [1000 * T / s for s in sub["subtractive"]]
            writer.writerow(
                {
                    "implementation": "compiled-subtractive",
                    "particles": 1000,
                    "steps": T,
                    "repeats": len(sub_rates),
                    "rate_median": statistics.median(sub_rates),
                    "rate_min": min(sub_rates),
                    "rate_max": max(sub_rates),
                    "filter_s_median": med,
                    "whole_run_s": med,
                    "ate_m": statistics.median(sub["ate"]),
                    "note": "compiled PF with extractor=subtractive (fast), whole run",
                }
            )
        writer.writerow(
            {
                "implementation": "compiled-jit-warmup",
                "particles": 64,
                "steps": 3,
                "filter_s_median": jit_s,
                "note": "compile or cache-load time, excluded from rates",
            }
        )
    print(f"\nwrote {out_csv}")
    return rows


def table_lines(rows: list[dict[str, Any]]) -> list[str]:
    """The speed table as Markdown lines."""
    out = [
        "| implementation | N | steps | particle-steps/s (median, min-max) | vs numpy "
        "| whole run | peak RSS | ATE |",
        "|---|---:|---:|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        rss = f"{r['peak_rss_mb']:.0f} MB" if np.isfinite(r["peak_rss_mb"]) else "-"
        ratio = f"{r['ratio_to_numpy']:.2f}x" if np.isfinite(r["ratio_to_numpy"]) else "-"
        out.append(
            f"| {r['implementation']} | {r['particles']:,} | {r['steps']} "
            f"| {fmt_rate(r['rate_median'])} ({r['rate_min'] / 1e6:.2f}-"
            f"{r['rate_max'] / 1e6:.2f}) | {ratio} "
            f"| {r['whole_run_s']:.3g} s | {rss} | {r['ate_m']:.3f} m |"
        )
    return out


def print_table(rows: list[dict[str, Any]]) -> None:
    print()
    print("\n".join(table_lines(rows)))


def write_markdown(path: Path, rows: list[dict[str, Any]], argv: list[str]) -> None:
    """The speed table as a results page (command, date, machine; :mod:`eval.resultsdoc`)."""
    from eval.resultsdoc import command_line, write_results_page

    intro = [
        "Particle-steps per second of filter time of this project's compiled and numpy "
        "particle filters and of the peer libraries, on the same filter: the bundled default "
        "dataset (1010 steps), the lab's seed models, unknown start, systematic resampling "
        "after every update, weighted-mean estimate. Median and min-max over the repeats; the "
        "runs are interleaved in one process; JIT compile or cache-load time is excluded. "
        "`whole run` is 1010 steps at the median rate; `steps` below 1010 means the run was "
        "cut to its first steps by `--max-run-seconds`. Peak RSS is measured per "
        "configuration in a fresh child process. See "
        "[Why the compiled path is fast](../explanation/compiled.md).",
    ]
    seed = [r for r in rows if r.get("scenario", "seed") == "seed"]
    presets = [r for r in rows if r.get("scenario", "seed") != "seed"]
    lines = table_lines(seed)
    if presets:
        lines += [
            "",
            "The presets' particle filters on their own models and data, compiled and numpy path "
            "interleaved in the same run (the presets' robustness techniques turned off, so both "
            "paths run the same filter; `python -m eval.bench_techniques` times the techniques "
            "on the compiled path); CPU time is the process's over the run:",
            "",
            *preset_lines(presets),
        ]
    write_results_page(path, "Speed", command_line("eval.bench", argv), intro, lines)


def parse_sizes(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(float(s)) for s in text.split(",") if s.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--sizes: comma-separated numbers, got {text!r}"
        ) from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError("--sizes: particle counts must be >= 1")
    return sizes


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:
        _child(argv[1], int(argv[2]), int(argv[3]), int(argv[4]))
        return 0
    if argv[:1] == ["--preset-child"]:
        _preset_child(argv[1], bool(int(argv[2])), int(argv[3]), int(argv[4]))
        return 0
    ap = ArgumentParser(
        prog="python -m eval.bench",
        description=__doc__.splitlines()[0].replace("``", ""),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  python -m eval.bench --quick                      # a minute: N = 1e3, 1e4\n"
        "  python -m eval.bench --sizes 1e5 --impls compiled,numpy --repeats 5\n"
        "  python -m eval.bench --markdown docs/results/speed.md   # the results page\n"
        "\nexit codes: 0 done, 2 bad arguments",
    )
    ap.add_argument(
        "--sizes",
        type=parse_sizes,
        default=SIZES,
        help="particle counts, e.g. 1e3,1e5 (default: %(default)s)",
    )
    ap.add_argument(
        "--impls", default=",".join(IMPLEMENTATIONS), help="comma-separated (default: %(default)s)"
    )
    ap.add_argument(
        "--presets",
        default=",".join(PRESETS),
        help="presets whose PF to time, or 'none' (default: %(default)s)",
    )
    ap.add_argument(
        "--preset-sizes",
        type=parse_sizes,
        default=PRESET_SIZES,
        help="particle counts of the preset rows (default: %(default)s)",
    )
    ap.add_argument("--repeats", type=int, default=3, help="timed runs of each (default: 3)")
    ap.add_argument(
        "--max-run-seconds",
        type=float,
        default=30.0,
        help="cut longer runs to their first steps (default: 30)",
    )
    ap.add_argument("--quick", action="store_true", help="N = 1e3, 1e4; 2 repeats; short runs")
    ap.add_argument("--no-rss", action="store_true", help="skip the child-process RSS runs")
    ap.add_argument(
        "--out",
        type=Path,
        default=Path("outputs/bench/bench.csv"),
        help="CSV of every row (default: %(default)s)",
    )
    ap.add_argument(
        "--pause", type=float, default=0.3, help="idle seconds before each timed run (0.3)"
    )
    ap.add_argument(
        "--markdown", type=Path, default=None, help="also write the table as a results page"
    )
    args = ap.parse_args(argv)
    impls = tuple(s.strip() for s in args.impls.split(",") if s.strip())
    presets = tuple(p.strip() for p in args.presets.split(",") if p.strip() not in ("", "none"))
    bad_presets = sorted(set(presets) - set(PRESETS))
    if bad_presets:
        print(
            f"error: unknown preset(s) {bad_presets}; valid: {', '.join(PRESETS)}", file=sys.stderr
        )
        return 2
    bad = sorted(set(impls) - set(IMPLEMENTATIONS))
    if bad or args.repeats < 1 or args.max_run_seconds <= 0 or args.pause < 0:
        print(
            f"error: unknown implementation(s) {bad}; valid: {', '.join(IMPLEMENTATIONS)}"
            if bad
            else "error: --repeats must be >= 1, --max-run-seconds > 0 and --pause >= 0",
            file=sys.stderr,
        )
        return 2
    sizes = args.sizes
    repeats, limit = args.repeats, args.max_run_seconds
    if args.quick:
        sizes = tuple(s for s in sizes if s <= 10_000) or (1_000,)
        repeats, limit = min(repeats, 2), min(limit, 3.0)
        args.pause = min(args.pause, 0.05)
    os.environ.setdefault("PYTHONHASHSEED", "0")
    preset_sizes = args.preset_sizes
    if args.quick:
        preset_sizes = tuple(s for s in preset_sizes if s <= 10_000) or (1_000,)
    rows = bench(
        sizes, impls, repeats, limit, args.out, not args.no_rss, args.pause, presets, preset_sizes
    )
    if args.markdown is not None:
        write_markdown(args.markdown, rows, argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
