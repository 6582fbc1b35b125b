"""Benchmark of the extractors: ``python -m eval.bench_extraction [--n 1000] [--repeats 200]``.

Times ``max_weight``, ``mean``, fast ``subtractive`` and ``subtractive_exact`` on particle
clouds of N particles (the median of ``repeats`` calls, after a warm-up), prints the ratio of
the exact to the fast clustering, and checks their agreement: the fraction of clouds on which
both pick the same particle and the worst ratio of the fast pick's exact potential to the
maximum. Clouds: a compact Gaussian (a converged PF), two weighted clusters, a uniform 12 m box
(the unknown start) and the weighted particles of a real seed-PF run every 50 steps.
Timings depend on the machine and its load; run it on a quiet one and compare ratios.
"""

from __future__ import annotations

import argparse
import functools
import time
from collections.abc import Callable

import numpy as np

from estimators import extraction
from estimators.base import FloatArray
from models.base import POSE_SPACE


def _clouds(n: int, rng: np.random.Generator) -> dict[str, list[tuple[FloatArray, FloatArray]]]:
    out: dict[str, list[tuple[FloatArray, FloatArray]]] = {}
    comp, two, box = [], [], []
    for _ in range(20):
        p = np.column_stack([rng.normal(0, 0.15, (n, 2)), rng.normal(0, 0.05, n)])
        comp.append((p, rng.dirichlet(np.ones(n))))
        k = n // 2
        q = np.vstack(
            [
                np.column_stack([rng.normal(0, 0.1, (k, 2)), np.zeros(k)]),
                np.column_stack([rng.normal(1.5, 0.1, (n - k, 2)), np.zeros(n - k)]),
            ]
        )
        w = np.concatenate([np.full(k, 0.6 / k), np.full(n - k, 0.4 / (n - k))])
        w = w * rng.uniform(0.5, 1.5, n)
        two.append((q, w / w.sum()))
        b = np.column_stack([rng.uniform(-1, 11, (n, 2)), np.zeros(n)])
        wb = np.exp(-np.sum((b[:, :2] - [3.0, -2.0]) ** 2, axis=1) / 2.0)
        box.append((b, wb / wb.sum()))
    out["compact"], out["two clusters"], out["uniform box"] = comp, two, box
    out["seed PF run"] = _pf_clouds(n)
    return out


def _pf_clouds(n: int) -> list[tuple[FloatArray, FloatArray]]:
    from datasets.simulate import SimConfig, simulate_episode
    from estimators.particle_filter import ParticleFilter
    from estimators.weights import normalize
    from eval import wiring

    ep = simulate_episode(SimConfig(), seed=0)
    cfg = {
        "estimator": {"name": "pf"},
        "motion": {"name": "seed", "sigma_yaw": 0.024, "mean_speed": None},
        "measurement": {"name": "seed", "sigma": 0.1, "landmark": None},
        "particles": n,
        "resample_threshold": None,
        "resampler": {"name": "systematic"},
        "extractor": {"name": "max_weight"},
    }
    pf = wiring.build_estimator(cfg, ep)
    assert isinstance(pf, ParticleFilter)
    pf.reset(wiring.build_prior({"kind": "unknown"}, ep), np.random.default_rng(0))
    clouds = []
    for k in range(ep.n_steps):
        rows = ep.measurements[k]
        if k % 50 == 0 and len(rows):
            # The weighted cloud the extractor sees: predicted particles and updated weights.
            pf._particles = pf.motion.sample(pf._particles, ep.controls[k], ep.dt[k], pf._rng)
            lw = pf.measurement.log_likelihood(rows, pf._particles)
            clouds.append((pf._particles.copy(), normalize(lw)[0]))
            pf._particles = pf._particles[pf.resampler(pf._rng, normalize(lw)[0], n)]
        else:
            pf.step(float(ep.dt[k]), ep.controls[k], rows)
    return clouds


def _median_ms(fn: Callable[[], object], repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--radius", type=float, default=extraction.DEFAULT_RADIUS)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    clouds = _clouds(args.n, rng)
    print(f"N = {args.n}, radius = {args.radius} m, median of {args.repeats} calls (ms)")
    print(
        f"{'cloud':<14} {'max_weight':>10} {'mean':>8} {'subtr.':>8} {'exact':>8} "
        f"{'exact/fast':>10} {'same pick':>9} {'worst P ratio':>13}"
    )
    for name, items in clouds.items():
        p0, w0 = items[0]
        t = {}
        for key in ("max_weight", "mean", "subtractive", "subtractive_exact"):
            opts = {} if key in ("max_weight", "mean") else {"radius": args.radius}
            fn = extraction.make(key, **opts)
            reps = args.repeats if key != "subtractive_exact" else max(5, args.repeats // 20)
            t[key] = _median_ms(functools.partial(fn, p0, w0, POSE_SPACE), reps)
        same, worst = 0, 1.0
        for p, w in items:
            fast = extraction.subtractive(p, w, POSE_SPACE, radius=args.radius)
            exact = extraction.subtractive_exact(p, w, POSE_SPACE, radius=args.radius)
            same += bool(np.array_equal(fast, exact))
            pots = extraction.subtractive_potentials(p[:, :2], w, args.radius)
            i_fast = int(np.flatnonzero(np.all(p == fast, axis=1))[0])
            worst = min(worst, float(pots[i_fast] / pots.max()))
        print(
            f"{name:<14} {t['max_weight']:>10.3f} {t['mean']:>8.3f} {t['subtractive']:>8.3f} "
            f"{t['subtractive_exact']:>8.2f} {t['subtractive_exact'] / t['subtractive']:>10.1f} "
            f"{same:>4}/{len(items):<4} {worst:>13.6f}"
        )


if __name__ == "__main__":
    main()
