"""The 10,000-run sweep: resamplers x extractors x particle counts x seeds on the default dataset.

    python scripts/bench_sweep_10k.py [--seeds 100] [--n-jobs 2] [--runs-per-job 50]
                                      [--sweep-dir outputs/sweeps/big]

4 resamplers x 3 extractors x 9 particle counts (10 ... 1000) x ``--seeds`` seeds (100: 10,800
runs) through the joblib launcher, batched (``hydra.sweeper.runs_per_job``), report disabled
during the sweep; then the report on its own (``python -m eval.report``). Prints the sweep's
wall and CPU time, the report's wall time and the report's peak memory (maximum resident set
size of its process). With fewer ``--seeds`` it measures a slice of the sweep (and says so).
``subtractive_exact`` is left out: it is the O(N^2) reference of the subtractive extractor
(tens of seconds for one 500-particle run), there to test the fast one against.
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
    "extractor=max_weight,mean,subtractive",
    "particles=10,20,30,50,100,200,300,500,1000",
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--n-jobs", type=int, default=2)
    ap.add_argument("--runs-per-job", type=int, default=50)
    ap.add_argument("--sweep-dir", type=Path, default=REPO / "outputs" / "sweeps" / "big")
    args = ap.parse_args()
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}
    n_runs = 4 * 3 * 9 * args.seeds
    cmd = [
        sys.executable, "-m", "eval", "-m",
        "hydra/launcher=joblib", f"hydra.launcher.n_jobs={args.n_jobs}",
        f"hydra.sweeper.runs_per_job={args.runs_per_job}",
        *GRID, f"seed=range({args.seeds})", "output.plots=false", "output.progress=false",
        "hydra.callbacks.sweep.report=false", f"hydra.sweep.dir={args.sweep_dir}",
    ]  # fmt: skip
    print("$ " + " ".join(cmd[1:]), flush=True)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
    sweep_s = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    summary = next((ln for ln in proc.stdout.splitlines() if ln.startswith("sweep: ")), "")
    print(
        f"sweep of {n_runs} runs: {sweep_s:.1f} s wall, {cpu:.1f} s CPU (user + system, "
        f"workers included; {cpu / n_runs * 1e3:.0f} ms per run) (exit {proc.returncode}) "
        f"[{summary}]"
    )
    if proc.returncode not in (0, 1):
        sys.exit(proc.stderr[-2000:])
    sys.path.insert(0, str(REPO / "scripts"))
    from bench_report import measure_report

    report_s, rss_mb, code = measure_report(args.sweep_dir)
    print(f"report: {report_s:.1f} s wall, peak RSS {rss_mb:.0f} MB (exit {code})")
    print(f"sweep + report: {(sweep_s + report_s) / 60:.1f} min for {n_runs} runs")
    if args.seeds != 100:
        print(f"(a slice: {args.seeds} of 100 seeds)")


if __name__ == "__main__":
    main()
