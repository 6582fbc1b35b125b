"""``python -m eval.bench_techniques``: what a PF robustness technique costs on the compiled path.

For each preset and particle count, the preset's PF runs on the compiled path twice in one
process, interleaved within each repeat: with every technique of the ``pf`` block off (the
rows of ``python -m eval.bench``), and with the chosen techniques at the preset's own settings
(``--techniques``, e.g. ``regularisation``; ``all``: every technique the preset turns on). The
table gives the median filter time (:attr:`~estimators.run.FilterResult.runtime_s`, JIT
excluded) of each and their ratio, the figure the robustness techniques are held to (within
2x of the cost without them). ``--start unknown`` runs the unknown start (the initialisation
from the first measurement acts there only).

Techniques the compiled engine does not cover make the filter fall back to the numpy path;
such a row says so (``path numpy``) and its ratio compares numpy with compiled.

Examples::

    python -m eval.bench_techniques --presets lab3 --techniques regularisation
    python -m eval.bench_techniques --presets speed_lidar --techniques resetting \
        --start unknown --set pf.resetting.reset=false

Exit codes: 0 done, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from typing import Any

import numpy as np

from estimators.run import run_filter
from eval import wiring
from eval.bench import PRESETS, TECHNIQUES_OFF, parse_sizes

#: The ``pf`` block's techniques and the overrides of :data:`eval.bench.TECHNIQUES_OFF` that
#: turn each off.
OFF: dict[str, tuple[str, ...]] = {
    "regularisation": ("pf.regularisation.enabled=false",),
    "proposal": ("pf.proposal.enabled=false",),
    "tempering": ("pf.tempering.enabled=false",),
    "kld": ("pf.kld.enabled=false",),
    "resetting": ("pf.resetting.init_fraction=0", "pf.resetting.reset=false"),
}


def compose(
    preset: str, techniques: tuple[str, ...], start: str | None, extra: tuple[str, ...] = ()
) -> dict[str, Any]:
    """The preset's config with every technique off except ``techniques``, then ``extra``."""
    from eval.robustness import compose as hydra_compose

    keep = {o for t in techniques for o in OFF[t]}
    begin = [f"start={start}"] if start else []
    return hydra_compose(
        [*PRESETS[preset], *[o for o in TECHNIQUES_OFF if o not in keep], *begin, *extra,
         "output.plots=false"]
    )  # fmt: skip


def timed_run(cfg: dict[str, Any], episode: Any, n: int, seed: int, steps: int) -> tuple[Any, ...]:
    """``(filter seconds, the path that ran, mean particle count)`` of one compiled run."""
    est = wiring.build_estimator(
        {**cfg, "particles": n, "estimator": {**cfg["estimator"], "compiled": "auto"}}, episode
    )
    prepare = getattr(est, "prepare", None)
    if prepare is not None:
        prepare()
    fr = run_filter(
        est,
        t=episode.t[:steps],
        dt=episode.dt[:steps],
        controls=episode.controls[:steps],
        measurements=episode.measurements[:steps],
        prior=wiring.build_prior(cfg["start"], episode),
        rng=np.random.default_rng(seed),
        snapshot_every=0,
    )
    path = "compiled" if getattr(est, "uses_compiled", False) else "numpy"
    counts = fr.particle_count
    mean_count = float(np.mean(counts)) if counts is not None and len(counts) else float(n)
    return fr.runtime_s, path, mean_count


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m eval.bench_techniques",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--presets", default="lab3", help="comma-separated: " + ",".join(PRESETS))
    p.add_argument("--techniques", default="all", help="comma-separated: " + ",".join(OFF))
    p.add_argument("--sizes", default="1000,100000", help="particle counts (1000,100000)")
    p.add_argument("--repeats", type=int, default=5, help="timed runs of each (5)")
    p.add_argument("--steps", type=int, default=0, help="first steps only (0: all)")
    p.add_argument("--start", choices=["known", "unknown"], default=None)
    p.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="overrides of the run with the techniques (e.g. pf.resetting.reset=false)",
    )
    try:
        args = p.parse_args(argv)
        presets = tuple(s for s in args.presets.split(",") if s)
        bad = [s for s in presets if s not in PRESETS]
        techniques = tuple(OFF) if args.techniques == "all" else tuple(args.techniques.split(","))
        bad += [t for t in techniques if t not in OFF]
        if bad or args.repeats < 1 or args.steps < 0:
            raise ValueError(f"unknown preset or technique, or bad count: {bad}")
        sizes = parse_sizes(args.sizes)
    except (ValueError, SystemExit) as err:
        if isinstance(err, SystemExit) and err.code == 0:
            return 0
        print(f"python -m eval.bench_techniques: error: {err}", file=sys.stderr)
        return 2
    print("preset       N        without_s   with_s    ratio  path      mean_N")
    for preset in presets:
        off = compose(preset, (), args.start)
        on = compose(preset, techniques, args.start, tuple(args.set))
        episode = wiring.build_dataset(dict(off["dataset"]))
        steps = args.steps or episode.n_steps
        for n in sizes:
            timed_run(off, episode, 64, 0, 3)  # JIT, caches
            timed_run(on, episode, 64, 0, 3)
            t_off: list[float] = []
            t_on: list[float] = []
            path, count = "", 0.0
            for r in range(args.repeats):
                t_off.append(timed_run(off, episode, n, r, steps)[0])
                t, path, count = timed_run(on, episode, n, r, steps)
                t_on.append(t)
                time.sleep(0.1)
            a, b = statistics.median(t_off), statistics.median(t_on)
            print(f"{preset:12s} {n:<8d} {a:9.3f}  {b:9.3f}  {b / a:6.2f}  {path:8s}  {count:8.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
