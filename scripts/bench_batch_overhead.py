"""Per-run overhead of a batched sweep beyond the filter's own time.

    python scripts/bench_batch_overhead.py [--runs 100] [--repeats 3] [--particles 1000]

Runs ``--runs`` runs of the default dataset (seeds 0..runs-1) as one batch job, in this process,
the way a job of ``hydra.sweeper.runs_per_job`` runs them (eval.batch.run_batch), after a
warm-up batch (imports, compiled kernels, the dataset). Prints, per repeat and as the median:
the batch's wall time per run, the filter's own time per run (``runtime_s``, the time inside
the estimator), and their difference: what each run costs beyond its filter (config
checks, building the estimator and prior, metrics, writing steps.csv, belief.npz,
metrics.json and the .hydra files).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def configs(n: int, particles: int, first_seed: int = 0) -> list[dict]:
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    out = []
    with initialize_config_dir(config_dir=str(REPO / "configs"), version_base="1.3"):
        base = compose("config", [f"particles={particles}", "output.plots=false"])
        plain = OmegaConf.to_container(base, resolve=True)
    assert isinstance(plain, dict)
    for s in range(first_seed, first_seed + n):
        cfg = json.loads(json.dumps(plain))
        cfg["seed"] = s
        out.append(cfg)
    return out


def one_batch(root: Path, cfgs: list[dict]) -> tuple[float, float]:
    from eval.batch import run_batch, write_batches
    from eval.results import load_metrics
    from eval.sweeper import PlannedRun

    runs = [
        PlannedRun((f"seed={c['seed']}",), root / f"seed={c['seed']}", c, finished=False)
        for c in cfgs
    ]
    (job,) = write_batches(root, runs, per_job=len(runs))
    spec = job[0].removeprefix("+sweep_batch=")
    t0 = time.perf_counter()
    failed = run_batch(spec)
    wall = time.perf_counter() - t0
    assert failed == 0
    filt = sum(float(load_metrics(r.out_dir)["runtime_s"]) for r in runs)
    return wall / len(runs), filt / len(runs)


def breakdown(root: Path, particles: int, n: int = 20) -> None:
    """Thread CPU time per run of each step outside the filter (median of ``n`` calls): less
    sensitive to other processes than wall time."""
    from estimators.run import clean_all_rows, run_filter
    from eval import runner, wiring
    from eval.batch import _hydra_files
    from eval.results import save_run

    cfg = configs(1, particles)[0]
    episode = wiring.build_dataset(cfg["dataset"])
    est = wiring.build_estimator(cfg, episode)
    prior = wiring.build_prior(cfg["start"], episode)
    est.prepare()
    fr = run_filter(est, t=episode.t, dt=episode.dt, controls=episode.controls,
                    measurements=episode.measurements, prior=prior,
                    rng=runner.make_rng(0))  # fmt: skip
    m, steps = runner.summarize(cfg, episode, fr, est.state_space.pose_indices)
    arrays = runner.belief_arrays(episode, fr, est.state_space.pose_indices)
    result = runner.RunResult(metrics={**m, "config": cfg}, steps=steps, arrays=arrays)
    parts = {
        "validate_config": lambda: wiring.validate_config(cfg),
        "build_estimator + prior": lambda: (
            wiring.build_estimator(cfg, episode),
            wiring.build_prior(cfg["start"], episode),
        ),
        "prepare (kernels, once warm)": est.prepare,
        "clean measurement rows": lambda: clean_all_rows(episode.measurements),
        "summarize (metrics, steps table)": lambda: runner.summarize(
            cfg, episode, fr, est.state_space.pose_indices
        ),
        "belief_arrays": lambda: runner.belief_arrays(episode, fr, est.state_space.pose_indices),
        "save_run (3 files)": lambda: save_run(result, root / "bd"),
        "TUM files": lambda: runner.write_tum_files(result, root / "bd"),
        ".hydra files": lambda: _hydra_files(root / "bd", cfg, ["seed=0"]),
    }
    total = 0.0
    for name, fn in parts.items():
        times = []
        for _ in range(n):
            t0 = time.thread_time()
            fn()
            times.append(time.thread_time() - t0)
        med = statistics.median(times)
        total += med
        print(f"  {name:34s} {med * 1e3:7.2f} ms CPU")
    print(f"  {'sum':34s} {total * 1e3:7.2f} ms CPU per run")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--particles", type=int, default=1000)
    args = ap.parse_args()
    import contextlib
    import io

    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        root = Path(tmp)
        with contextlib.redirect_stdout(io.StringIO()):
            one_batch(root / "warm", configs(3, args.particles, first_seed=10_000))
        for r in range(args.repeats):
            cfgs = configs(args.runs, args.particles)
            with contextlib.redirect_stdout(io.StringIO()):
                wall, filt = one_batch(root / f"rep{r}", cfgs)
            rows.append((wall, filt))
            print(
                f"repeat {r + 1}: {args.runs} runs, wall {wall * 1e3:.1f} ms/run, filter "
                f"{filt * 1e3:.1f} ms/run, overhead {(wall - filt) * 1e3:.1f} ms/run"
            )
        print("per-run steps outside the filter (thread CPU time, median of 20):")
        breakdown(root, args.particles)
    over = statistics.median(w - f for w, f in rows)
    print(
        f"median overhead beyond the filter: {over * 1e3:.1f} ms/run wall "
        f"({args.particles} particles, default dataset, {args.runs} runs per batch)"
    )


if __name__ == "__main__":
    main()
