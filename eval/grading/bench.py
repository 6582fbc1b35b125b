"""Harness overhead benchmark: ``python -m eval.grading.bench [--repeats 5]``.

Runs the reference solution (``templates/reference.py``) on the first test of the default
rubric twice per repeat: in this process with :func:`estimators.run.run_filter`, and through
the grading child (:func:`eval.grading.sandbox.run_in_child`), checks that both give the same
estimates, and prints the medians, the per-step overhead of the pipe protocol and the ratio.
Timings on a shared machine are noisy: compare figures from the same run only.
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import time
from pathlib import Path

import numpy as np

from estimators.run import run_filter
from eval.grading.grader import episode_for, make_context, make_prior
from eval.grading.rubric import load_rubric
from eval.grading.sandbox import REPO_ROOT, Limits, run_in_child


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m eval.grading.bench")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    # Imported by name: templates/ is students' code, not a package mypy checks.
    make_estimator = importlib.import_module("templates.reference").make_estimator

    test = load_rubric("default").tests[0]
    episode = episode_for(test)
    ctx, prior = make_context(test, episode), make_prior(test, episode)
    inproc, child, start = [], [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        fr = run_filter(
            make_estimator(ctx),
            t=episode.t,
            dt=episode.dt,
            controls=episode.controls,
            measurements=episode.measurements,
            prior=prior,
            rng=np.random.default_rng(np.random.SeedSequence(test.seed)),
            snapshot_every=0,
        )
        inproc.append(time.perf_counter() - t0)
        run = run_in_child(
            Path(REPO_ROOT / "templates" / "reference.py"), episode, ctx, prior, test.seed, Limits()
        )
        if not run.ok or not np.array_equal(run.poses, fr.means[:, :3]):
            raise SystemExit(f"the child run differs from the in-process run: {run.reason}")
        imp = float(run.details["import_s"])
        child.append(run.wall_s - imp)
        start.append(imp)
    a, b, s = statistics.median(inproc), statistics.median(child), statistics.median(start)
    n = episode.n_steps
    print(
        f"{test.name}: {n} steps, {test.particles} particles, median of {args.repeats}\n"
        f"  in-process run_filter  {a:.3f} s\n"
        f"  through the child      {b:.3f} s (plus {s:.3f} s to start Python and import)\n"
        f"  protocol overhead      {(b - a) / n * 1e6:.0f} us per step; ratio {b / a:.2f}"
    )


if __name__ == "__main__":
    main()
