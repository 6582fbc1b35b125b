"""``python -m eval.accuracy``: the accuracy table of the estimator family on simulated runs.

Each row is one estimator and model combination (a set of ``python -m eval`` overrides), run
on the simulated lab scenario ``dataset=sim dataset.seed=S`` for each dataset seed S (S = 0 is
the bundled default dataset) with the filter's ``seed=0``. A cell lists the value of every
dataset seed, ``a / b / c``. The runs are composed with Hydra's compose API from the same
configs as the CLI and run in this process; nothing is read from earlier runs.

``--markdown FILE`` writes the table as a results page (command, date, machine; see
:mod:`eval.resultsdoc`). Exit codes: 0 done; 2 bad arguments.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from typing import Any

from eval.resultsdoc import command_line, write_results_page

#: (label, overrides) of each row.
VARIANTS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("PF, seed models (the lab)", ("experiment=lab4_report",)),
    ("PF, seed models, subtractive", ("experiment=lab4_report", "extractor=subtractive")),
    ("EKF, seed models", ("estimator=ekf",)),
    ("UKF, seed models", ("estimator=ukf",)),
    ("EKF, speed_state + lidar_frame", ("experiment=speed_lidar",)),
    ("UKF, speed_state + lidar_frame", ("experiment=speed_lidar", "estimator=ukf")),
    ("PF, speed_state + lidar_frame", ("experiment=speed_lidar", "estimator=pf")),
    ("EKF, same models, unknown start", ("experiment=speed_lidar", "start=unknown")),
    (
        "UKF, same models, unknown start",
        ("experiment=speed_lidar", "estimator=ukf", "start=unknown"),
    ),
    ("PF, same models, unknown start", ("experiment=speed_lidar", "estimator=pf", "start=unknown")),
    ("Lab 3 EKF (imu_accel + seed)", ("experiment=lab3_ekf",)),
    ("PF on the Lab 3 model", ("experiment=lab3_ekf", "estimator=pf", "measurement.sigma=0.1")),
)

#: (metrics.json key, heading, format) of each column.
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("path_rmse", "path RMSE (m)", "{:.3f}"),
    ("ate_rmse", "ATE RMSE (m)", "{:.3f}"),
    ("nees_mean", "NEES mean", "{:.3g}"),
    ("nees_in_bounds", "NEES in 95% bounds", "{:.2f}"),
    ("mean_ess", "mean ESS", "{:.0f}"),
)


def compose_run(overrides: list[str]) -> dict[str, Any]:
    """The resolved plain config of ``python -m eval OVERRIDES``."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from eval.docsgen import config_dir

    with initialize_config_dir(config_dir=str(config_dir()), version_base="1.3"):
        cfg = compose(config_name="config", overrides=overrides)
    plain = OmegaConf.to_container(cfg, resolve=False)
    assert isinstance(plain, dict)
    plain.pop("hydra", None)
    resolved = OmegaConf.to_container(OmegaConf.create(plain), resolve=True)
    assert isinstance(resolved, dict)
    return resolved  # type: ignore[return-value]


def measure(
    variants: tuple[tuple[str, tuple[str, ...]], ...], data_seeds: list[int], particles: int | None
) -> list[dict[str, Any]]:
    """Run every variant on every dataset seed; one row of per-seed metrics per variant."""
    from eval.runner import run

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (label, overrides) in enumerate(variants):
            per_seed: list[dict[str, Any]] = []
            for s in data_seeds:
                extra = [f"particles={particles}"] if particles else []
                cfg = compose_run(
                    [
                        *overrides,
                        "dataset=sim",
                        f"dataset.seed={s}",
                        "seed=0",
                        "output.plots=false",
                        "output.progress=false",
                        *extra,
                    ]
                )
                per_seed.append(run(cfg, Path(tmp) / f"{i}_{s}").metrics)
            rows.append({"label": label, "overrides": overrides, "runs": per_seed})
            print(f"  {label}: done", file=sys.stderr, flush=True)
    return rows


def _cell(runs: list[dict[str, Any]], key: str, fmt: str) -> str:
    values = [r.get(key) for r in runs]
    if all(v is None for v in values):
        return "–"
    return " / ".join("–" if v is None else fmt.format(v) for v in values)


def table_lines(rows: list[dict[str, Any]]) -> list[str]:
    """The Markdown table of :func:`measure`'s rows."""
    head = "| estimator and models | overrides | " + " | ".join(h for _, h, _ in COLUMNS) + " |"
    out = [head, "| --- | --- |" + " --- |" * len(COLUMNS)]
    for row in rows:
        over = " ".join(row["overrides"])
        cells = " | ".join(_cell(row["runs"], key, fmt) for key, _, fmt in COLUMNS)
        out.append(f"| {row['label']} | `{over}` | {cells} |")
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(
        prog="python -m eval.accuracy",
        description="Accuracy of the PF, EKF and UKF on simulated runs of the lab scenario.",
        epilog="example: python -m eval.accuracy --markdown docs/results/accuracy.md",
    )
    parser.add_argument("--seeds", type=int, default=3, help="dataset seeds 0..N-1 (3)")
    parser.add_argument("--particles", type=int, default=None, help="override every row's N")
    parser.add_argument("--rows", type=int, default=None, help="only the first N rows")
    parser.add_argument("--markdown", type=Path, default=None, help="write a results page")
    args = parser.parse_args(argv)
    if args.seeds < 1 or (args.particles is not None and args.particles < 1):
        print("error: --seeds and --particles must be >= 1", file=sys.stderr)
        return 2
    variants = VARIANTS[: args.rows] if args.rows else VARIANTS
    rows = measure(variants, list(range(args.seeds)), args.particles)
    lines = table_lines(rows)
    print("\n".join(lines))
    if args.markdown is not None:
        intro = [
            "Every estimator on the simulated lab scenario, `dataset=sim dataset.seed=S` for "
            f"S = {', '.join(str(s) for s in range(args.seeds))} (S = 0 is the bundled default "
            "dataset), filter `seed=0`; each cell lists the runs in that order. NEES is the "
            "position NEES, averaged over the steps where it is defined; a consistent filter "
            "has a mean near 2 and 0.95 of its steps inside the bounds (see "
            "[Filter consistency](../explanation/consistency.md)). Particle filters use "
            "1000 particles unless the overrides say otherwise.",
        ]
        write_results_page(
            args.markdown,
            "Accuracy",
            command_line("eval.accuracy", argv),
            intro,
            lines,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
