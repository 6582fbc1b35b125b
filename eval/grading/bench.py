"""Harness overhead benchmark: ``python -m eval.grading.bench [--repeats 5]``.

Runs the reference solution (``templates/reference.py``) on the first test of the default
rubric three times per repeat: in this process with :func:`estimators.run.run_filter`, and
through the grading child (:func:`eval.grading.sandbox.run_in_child`) once as a plain process
(``sandbox=process``) and once inside bubblewrap (``sandbox=bwrap``, skipped where it cannot
run), interleaved. It checks that all three give the same estimates and prints the medians:
the per-step overhead of the pipe protocol and, per test, the start-up cost (spawn, Python,
imports, until the submission is imported) of each sandbox and bubblewrap's extra cost over
the plain child. Timings on a shared machine are noisy: compare figures from the same run only.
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
from eval.grading.isolation import bwrap_problem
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
    kinds = ["process"] if bwrap_problem() else ["process", "bwrap"]
    inproc: list[float] = []
    child: dict[str, list[float]] = {k: [] for k in kinds}
    start: dict[str, list[float]] = {k: [] for k in kinds}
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
        for kind in kinds:
            run = run_in_child(
                Path(REPO_ROOT / "templates" / "reference.py"),
                episode,
                ctx,
                prior,
                test.seed,
                Limits(sandbox=kind),
            )
            if not run.ok or not np.array_equal(run.poses, fr.means[:, :3]):
                raise SystemExit(
                    f"the {kind} child run differs from the in-process run: {run.reason}"
                )
            imp = float(run.details["import_s"])
            child[kind].append(run.wall_s - imp)
            start[kind].append(imp)
    a = statistics.median(inproc)
    n = episode.n_steps
    lines = [
        f"{test.name}: {n} steps, {test.particles} particles, median of {args.repeats}",
        f"  in-process run_filter  {a:.3f} s",
    ]
    for kind in kinds:
        b, s = statistics.median(child[kind]), statistics.median(start[kind])
        lines.append(
            f"  child, sandbox={kind:<8} {b:.3f} s (plus {s:.3f} s to start and import); "
            f"protocol overhead {(b - a) / n * 1e6:.0f} us per step, ratio {b / a:.2f}"
        )
    if "bwrap" in kinds:
        extra = [x - y for x, y in zip(start["bwrap"], start["process"], strict=True)]
        whole = [
            (bs + bc) - (ps + pc)
            for bs, bc, ps, pc in zip(
                start["bwrap"], child["bwrap"], start["process"], child["process"], strict=True
            )
        ]
        lines.append(
            f"  bubblewrap start-up over the plain child: {statistics.median(extra):+.3f} s per "
            f"test (median of paired differences); whole test {statistics.median(whole):+.3f} s"
        )
    else:
        lines.append(f"  sandbox=bwrap not measured: {bwrap_problem()}")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
