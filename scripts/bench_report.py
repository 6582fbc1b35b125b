"""Time and memory of the report over a large sweep, without running its filters.

    python scripts/bench_report.py [--runs 11200] [--dir /tmp/bench-report]
    python scripts/bench_report.py --sweep-dir outputs/sweeps/big     # an existing sweep

Builds ``--runs`` run directories shaped like the 10,000-run sweep's (4 resamplers x 4
extractors x 7 particle counts x seeds on one dataset) from one real run on the default
dataset: each has its own ``metrics.json`` (its config, and metrics spread deterministically
around the real run's) and ``.hydra/overrides.yaml``, and hard links to the real run's
``steps.csv`` and ``belief.npz``. Then runs ``python -m eval.report`` on them in a fresh
process and prints its wall time and peak memory (maximum resident set size).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESAMPLERS = ("multinomial", "systematic", "stratified", "residual")
EXTRACTORS = ("max_weight", "mean", "subtractive", "subtractive_exact")
PARTICLES = (10, 20, 50, 100, 200, 500, 1000)
_MEASURE = """
import resource, sys, time
from eval.report import main
t0 = time.perf_counter()
code = main([sys.argv[1]])
took = time.perf_counter() - t0
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(f"REPORT {took:.2f} {rss:.0f} {code}")
"""


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}


def make_runs(root: Path, n: int) -> None:
    template = root / "template"
    if not (template / "metrics.json").exists():
        subprocess.run(
            [sys.executable, "-m", "eval", "output.plots=false", f"hydra.run.dir={template}"],
            cwd=REPO, env=env(), check=True, capture_output=True,
        )  # fmt: skip
    base = json.loads((template / "metrics.json").read_text())
    sweep = root / "sweep"
    seeds = -(-n // (len(RESAMPLERS) * len(EXTRACTORS) * len(PARTICLES)))
    grid = itertools.product(RESAMPLERS, EXTRACTORS, PARTICLES, range(seeds))
    for i, (res, ext, p, seed) in enumerate(itertools.islice(grid, n)):
        over = [f"resampler={res}", f"extractor={ext}", f"particles={p}", f"seed={seed}"]
        d = sweep / ",".join(sorted(over))
        (d / ".hydra").mkdir(parents=True, exist_ok=True)
        for f in ("steps.csv", "belief.npz"):
            if not (d / f).exists():
                os.link(template / f, d / f)
        cfg = json.loads(json.dumps(base["config"]))
        cfg.update(particles=p, seed=seed)
        cfg["resampler"]["name"], cfg["extractor"]["name"] = res, ext
        spread = 1.0 + 0.5 * ((i * 7919) % 1000) / 1000.0 + 1.0 / p
        m = {**base, "config": cfg, "particles": p, "seed": seed, "resampler": res}
        m.update(extractor=ext, path_rmse=base["path_rmse"] * spread)
        m["ate_rmse"] = base["ate_rmse"] * spread
        (d / "metrics.json").write_text(json.dumps(m))
        (d / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in over))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=11200)
    ap.add_argument("--dir", type=Path, default=Path("/tmp/bench-report"))
    ap.add_argument("--sweep-dir", type=Path, default=None)
    args = ap.parse_args()
    target = args.sweep_dir
    if target is None:
        t0 = time.perf_counter()
        make_runs(args.dir, args.runs)
        print(f"built {args.runs} run directories in {time.perf_counter() - t0:.1f} s")
        target = args.dir / "sweep"
    took, rss, code = measure_report(target)
    print(f"report of {target}: {took:.1f} s wall, peak RSS {rss:.0f} MB (exit {code})")


def measure_report(target: Path) -> tuple[float, float, int]:
    """``python -m eval.report TARGET`` in a fresh process: (wall s, peak RSS MB, exit code)."""
    proc = subprocess.run(
        [sys.executable, "-c", _MEASURE, str(target)],
        cwd=REPO, env=env(), capture_output=True, text=True,
    )  # fmt: skip
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("REPORT ")), None)
    if line is None:
        sys.exit(f"the report failed: {proc.stderr[-2000:]}")
    _, took, rss, code = line.split()
    return float(took), float(rss), int(code)


if __name__ == "__main__":
    main()
