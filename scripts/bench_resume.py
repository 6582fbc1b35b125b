"""Time repeating a finished sweep: the tutorial's 140-run Fig. 6 study.

    python scripts/bench_resume.py [--sweep-dir outputs/sweeps/fig6] [--repeats 3]

Runs the sweep once (it completes whatever is missing; the first time, all 140 runs), then
repeats the identical command ``--repeats`` times, each of which finds every run finished and
the report up to date. Prints the wall time of each repeat and the median. The command is the
tutorial's, with the joblib launcher on 2 workers.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FIG6 = [
    "hydra/launcher=joblib",
    "hydra.launcher.n_jobs=2",
    "particles=10,20,50,100,200,500,1000",
    "start=known,unknown",
    "seed=range(10)",
    "output.plots=false",
]


def sweep(sweep_dir: Path) -> tuple[float, float, str]:
    """Wall time, CPU time (user + system, the process and its workers) and summary line."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "eval", "-m", *FIG6, f"hydra.sweep.dir={sweep_dir}"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
    )
    took = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        sys.exit(f"the sweep failed ({proc.returncode}): {proc.stderr[-2000:]}")
    summary = next((ln for ln in proc.stdout.splitlines() if ln.startswith("sweep: ")), "")
    return took, cpu, summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep-dir", type=Path, default=REPO / "outputs" / "sweeps" / "fig6")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    first, cpu, summary = sweep(args.sweep_dir)
    print(f"first (completes the sweep): {first:.2f} s wall, {cpu:.2f} s CPU  [{summary}]")
    times, cpus = [], []
    for i in range(args.repeats):
        took, cpu, summary = sweep(args.sweep_dir)
        times.append(took)
        cpus.append(cpu)
        print(f"repeat {i + 1}: {took:.2f} s wall, {cpu:.2f} s CPU  [{summary}]")
    print(
        f"median repeat of the finished 140-run sweep: {statistics.median(times):.2f} s wall, "
        f"{statistics.median(cpus):.2f} s CPU (user + system)"
    )


if __name__ == "__main__":
    main()
