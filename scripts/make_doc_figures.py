"""Regenerate the figures of the documentation and the README into docs/assets/.

    python scripts/make_doc_figures.py [--seeds 5] [--jobs 2]

It runs the commands the tutorial shows, at the tutorial's sizes, and copies their figures:

* ``tutorial-trajectory.png``, ``tutorial-error.png``: ``python -m eval estimator=pf
  particles=1000`` (the particle cloud every 50 steps; the running path RMSE);
* ``fig6.png``, ``family-tracks.png``, ``family-running.png``: a PF particle sweep (known and
  unknown start) beside the EKF and the UKF, and its report (``python -m eval.report``).

``fig6.png`` is also the README's figure. The figures are committed; rerun this script when a
change alters them.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ASSETS = ROOT / "docs" / "assets"


def _run(args: list[str], cwd: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    print("$ " + " ".join(args), flush=True)
    subprocess.run([sys.executable, *args], cwd=cwd, env=env, check=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeds per sweep point (5)")
    parser.add_argument("--jobs", type=int, default=2, help="joblib workers (2)")
    args = parser.parse_args()
    ASSETS.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        run_dir = work / "outputs" / "runs" / "pf"
        _run(["-m", "eval", "estimator=pf", "particles=1000", f"hydra.run.dir={run_dir}"], work)
        shutil.copy(run_dir / "trajectory.png", ASSETS / "tutorial-trajectory.png")
        shutil.copy(run_dir / "error.png", ASSETS / "tutorial-error.png")
        sweeps = work / "outputs" / "sweeps" / "family"
        common = [
            "hydra/launcher=joblib",
            f"hydra.launcher.n_jobs={args.jobs}",
            "start=known,unknown",
            f"seed=range({args.seeds})",
            "output.plots=false",
            "hydra.callbacks.sweep.report=false",
        ]
        _run(
            [
                "-m",
                "eval",
                "-m",
                "estimator=pf",
                "particles=10,20,50,100,200,500,1000",
                *common,
                f"hydra.sweep.dir={sweeps / 'pf'}",
            ],
            work,
        )
        _run(
            ["-m", "eval", "-m", "estimator=ekf,ukf", *common, f"hydra.sweep.dir={sweeps / 'kf'}"],
            work,
        )
        _run(["-m", "eval.report", str(sweeps)], work)
        figures = sweeps / "report_figures"
        for suffix, name in (
            ("particles_vs_rmse", "fig6.png"),
            ("best_trajectories", "family-tracks.png"),
            ("running_rmse", "family-running.png"),
        ):
            found = sorted(figures.glob(f"*_{suffix}.png"))
            if not found:
                raise SystemExit(f"error: the report wrote no *_{suffix}.png in {figures}")
            shutil.copy(found[0], ASSETS / name)
    for name in sorted(p.name for p in ASSETS.glob("*.png")):
        print(f"docs/assets/{name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
