"""The 10,000-run sweep: resamplers x extractors x particle counts x seeds on the default dataset.

    python scripts/bench_sweep_10k.py [--seeds 100] [--n-jobs 2] [--runs-per-job 50]
                                      [--sweep-dir outputs/sweeps/big]

4 resamplers x 4 extractors x 7 particle counts (10 ... 1000) x ``--seeds`` seeds (100: 11,200
runs) through the joblib launcher, batched (``hydra.sweeper.runs_per_job``), report disabled
during the sweep; then the report on its own (``python -m eval.report``). Prints the sweep's
wall time, the report's wall time and the report's peak memory (maximum resident set size of
its process). With fewer ``--seeds`` it measures a slice of the sweep (and says so).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
GRID = [
    "resampler=multinomial,systematic,stratified,residual",
    "extractor=max_weight,mean,subtractive,subtractive_exact",
    "particles=10,20,50,100,200,500,1000",
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--n-jobs", type=int, default=2)
    ap.add_argument("--runs-per-job", type=int, default=50)
    ap.add_argument("--sweep-dir", type=Path, default=REPO / "outputs" / "sweeps" / "big")
    args = ap.parse_args()
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}
    n_runs = 4 * 4 * 7 * args.seeds
    cmd = [
        sys.executable, "-m", "eval", "-m",
        "hydra/launcher=joblib", f"hydra.launcher.n_jobs={args.n_jobs}",
        f"hydra.sweeper.runs_per_job={args.runs_per_job}",
        *GRID, f"seed=range({args.seeds})", "output.plots=false", "output.progress=false",
        "hydra.callbacks.sweep.report=false", f"hydra.sweep.dir={args.sweep_dir}",
    ]  # fmt: skip
    print("$ " + " ".join(cmd[1:]), flush=True)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
    sweep_s = time.perf_counter() - t0
    summary = next((ln for ln in proc.stdout.splitlines() if ln.startswith("sweep: ")), "")
    print(f"sweep of {n_runs} runs: {sweep_s:.1f} s wall (exit {proc.returncode}) [{summary}]")
    if proc.returncode not in (0, 1):
        sys.exit(proc.stderr[-2000:])
    t0 = time.perf_counter()
    rep = subprocess.run(
        [sys.executable, "-m", "eval.report", str(args.sweep_dir)],
        cwd=REPO, env=env, capture_output=True, text=True,
    )  # fmt: skip
    report_s = time.perf_counter() - t0
    rss_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"report: {report_s:.1f} s wall, peak RSS {rss_mb:.0f} MB (exit {rep.returncode})")
    print(f"sweep + report: {(sweep_s + report_s) / 60:.1f} min for {n_runs} runs")
    if args.seeds != 100:
        print(f"(a slice: {args.seeds} of 100 seeds)")


if __name__ == "__main__":
    main()
