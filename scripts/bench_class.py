"""A generated class through joblib and through the local SLURM cluster: identical grades?
And how long does regrading it unchanged take?

    python scripts/bench_class.py [--students 500] [--dir /tmp/bench-class] [--no-slurm]

Writes ``--students`` variants of the starter (eval/grading/synthetic.py; every 50th raises
in ``step``), grades them on a one-test rubric (a 300-step simulated run, 100 particles) with
``hydra/launcher=joblib hydra.launcher.n_jobs=2``, then (unless ``--no-slurm``; needs the
cluster: ``scripts/slurm-local.sh up``, as root) with ``hydra/launcher=slurm``, and compares the
two ``grades.csv`` (every column but the wall time). Then repeats the joblib command into the
same output folder, which finds every student unchanged, and prints its wall time.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from eval.grading.synthetic import short_rubric, write_class  # noqa: E402

RUBRIC = short_rubric("bench-class")


def grade(root: Path, out: Path, launcher: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "eval.grade", f"submissions={root / 'subs'}",
         f"rubric={root / 'rubric.yaml'}", f"out={out}", *launcher],
        cwd=REPO, env=env, capture_output=True, text=True,
    )  # fmt: skip
    took = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.exit(f"grading failed ({proc.returncode}): {proc.stderr[-2000:]}")
    return took


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--students", type=int, default=500)
    ap.add_argument("--dir", type=Path, default=Path("/tmp/bench-class"))
    ap.add_argument("--no-slurm", action="store_true")
    args = ap.parse_args()
    root = args.dir
    write_class(root / "subs", args.students, broken_every=50)
    (root / "rubric.yaml").write_text(yaml.safe_dump(RUBRIC))
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}
    joblib = ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]
    took = grade(root, root / "joblib", joblib, env)
    print(f"joblib: {args.students} students graded in {took:.1f} s")
    frames = {"joblib": pd.read_csv(root / "joblib" / "grades.csv").drop(columns="wall_s")}
    if not args.no_slurm:
        up = subprocess.run([REPO / "scripts" / "slurm-local.sh", "up"], capture_output=True,
                            text=True)  # fmt: skip
        conf = re.search(r"export SLURM_CONF=(\S+)", up.stdout)
        if up.returncode != 0 or conf is None:
            sys.exit(f"no local SLURM cluster: {up.stderr.strip()}")
        slurm = ["hydra/launcher=slurm", "hydra.launcher.timeout_min=30", "hydra.launcher.mem_gb=1"]
        took = grade(root, root / "slurm", slurm, {**env, "SLURM_CONF": conf[1]})
        print(f"slurm: {args.students} students graded in {took:.1f} s")
        frames["slurm"] = pd.read_csv(root / "slurm" / "grades.csv").drop(columns="wall_s")
        same = frames["joblib"].equals(frames["slurm"])
        print(f"grades identical on joblib and SLURM: {same}")
    took = grade(root, root / "joblib", joblib, env)
    print(f"regrading the unchanged class (joblib, same out=): {took:.1f} s")


if __name__ == "__main__":
    main()
