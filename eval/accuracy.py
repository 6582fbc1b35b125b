"""``python -m eval.accuracy``: accuracy tables of the estimator family, as results pages.

Each row is one estimator and model combination (a set of ``python -m eval`` overrides), run
on simulated runs of the lab scenario ``dataset=sim dataset.seed=S`` for each dataset seed S
(each draws its own drive and sensor noise) with the filter's ``seed=0``. A cell lists the
value of every dataset seed, ``a / b / c``. The runs are composed with Hydra's compose API
from the same configs as the CLI and run in this process; nothing is read from earlier runs.

``--suite e205`` and ``--suite mrclam`` run the real logs instead (``--data-root``, by default
``../shared/data``): one row per log and estimator, mean ± sd over the filter seeds.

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


#: Real-data suites: (metrics.json key, heading, format) of their columns.
REAL_COLUMNS: dict[str, tuple[tuple[str, str, str], ...]] = {
    "e205": (
        ("path_rmse", "path RMSE (m)", "{:.4f}"),
        ("gps_rmse", "GPS RMSE (m)", "{:.2f}"),
        ("mean_log_likelihood", "mean log-lik. per update", "{:.2f}"),
        ("nis_mean_per_dof", "NIS per dof", "{:.2f}"),
    ),
    "mrclam": (
        ("ate_rmse", "ATE RMSE (m)", "{:.3f}"),
        ("heading_rmse", "heading RMSE (rad)", "{:.3f}"),
        ("ate_time_above_0_5m", "time with error > 0.5 m", "{:.3f}"),
        ("mean_log_likelihood", "mean log-lik. per update", "{:.2f}"),
    ),
}

#: Rows of the real-data suites: (label, overrides, filter seeds).
E205_ROWS: tuple[tuple[str, tuple[str, ...], int], ...] = (
    ("PF, the lab's (unknown start)", ("experiment=lab4_report",), 10),
    ("PF, the lab's, known start", ("experiment=lab4_report", "start=known"), 10),
    ("EKF, seed models", ("estimator=ekf",), 1),
    ("UKF, seed models", ("estimator=ukf",), 1),
    ("Lab 3 EKF", ("experiment=lab3_ekf",), 1),
    ("EKF, speed_state + lidar_frame", ("experiment=speed_lidar",), 1),
    ("UKF, speed_state + lidar_frame", ("experiment=speed_lidar", "estimator=ukf"), 1),
)
E205_RUNS = ("2020_2_26__16_59_7", "2020_2_26__17_21_59")
MRCLAM_ROWS: tuple[tuple[str, tuple[str, ...], int], ...] = (
    ("PF (N = 1000)", ("experiment=mrclam",), 3),
    ("EKF", ("experiment=mrclam", "estimator=ekf"), 1),
    ("UKF", ("experiment=mrclam", "estimator=ukf"), 1),
)


def _datasets(suite: str, root: Path) -> list[tuple[str, tuple[str, ...]]]:
    if suite == "e205":
        folder = root / "hmc_e205_pylon_square"
        return [
            (run, ("dataset=e205", f"dataset.path={folder / (run + '_filtered.csv')}"))
            for run in E205_RUNS
        ]
    return [
        (f"robot {r}", (f"dataset.root={root / 'MRCLAM_Dataset6'}", f"dataset.robot={r}"))
        for r in range(1, 6)
    ]


def measure_real(
    suite: str, root: Path, max_seeds: int | None, n_rows: int | None
) -> list[dict[str, Any]]:
    """Every row of a real-data suite on each of its logs, over its filter seeds."""
    from eval.runner import run

    rows_spec = E205_ROWS if suite == "e205" else MRCLAM_ROWS
    rows_spec = rows_spec[:n_rows] if n_rows else rows_spec
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for d, (data_label, data_over) in enumerate(_datasets(suite, root)):
            for i, (label, overrides, seeds) in enumerate(rows_spec):
                n = min(seeds, max_seeds) if max_seeds else seeds
                runs = []
                for seed in range(n):
                    over = [
                        *overrides,
                        *data_over,
                        f"seed={seed}",
                        "output.plots=false",
                        "output.progress=false",
                    ]
                    runs.append(run(compose_run(over), Path(tmp) / f"{d}_{i}_{seed}").metrics)
                out.append(
                    {"data": data_label, "label": label, "overrides": overrides, "runs": runs}
                )
                print(f"  {data_label}, {label}: done", file=sys.stderr, flush=True)
    return out


def _mean_sd(runs: list[dict[str, Any]], key: str, fmt: str) -> str:
    values = [float(r[key]) for r in runs if r.get(key) is not None]
    if not values:
        return "–"
    if len(values) == 1:
        return fmt.format(values[0])
    mean = sum(values) / len(values)
    sd = (sum((v - mean) ** 2 for v in values) / (len(values) - 1)) ** 0.5
    return f"{fmt.format(mean)} ± {fmt.format(sd)}"


def real_table_lines(suite: str, rows: list[dict[str, Any]]) -> list[str]:
    """The Markdown table of :func:`measure_real`'s rows (mean ± sd over seeds)."""
    cols = REAL_COLUMNS[suite]
    head = "| log | estimator | overrides | seeds | " + " | ".join(h for _, h, _ in cols) + " |"
    out = [head, "| --- | --- | --- | --- |" + " --- |" * len(cols)]
    for row in rows:
        cells = " | ".join(_mean_sd(row["runs"], key, fmt) for key, _, fmt in cols)
        over = " ".join(row["overrides"])
        out.append(f"| {row['data']} | {row['label']} | `{over}` | {len(row['runs'])} | {cells} |")
    return out


_INTROS = {
    "sim": (
        "Accuracy on simulated runs",
        "Every estimator on simulated runs of the lab scenario, `dataset=sim dataset.seed=S` "
        "for S = {S} (each seed draws its own drive around the square and its own sensor "
        "noise), filter `seed=0`; each cell lists the runs in that order. NEES is the "
        "position NEES, averaged over the steps where it is defined; a "
        "consistent filter has a mean near 2 and 0.95 of its steps inside the bounds (see "
        "[Filter consistency](../explanation/consistency.md)). Particle filters use 1000 "
        "particles unless the overrides say otherwise.",
    ),
    "e205": (
        "Accuracy on the lab's logs",
        "The lab's two recorded runs (`dataset=e205`, see "
        "[the real datasets](../how-to/real-datasets.md)); there is no ground truth, so the "
        "runs are scored against the expected square (`path_rmse`), the GPS (`gps_rmse`, as "
        "logged, about 7 s behind) and by the truth-free predictive log-likelihood and NIS. "
        "The mean log-likelihood compares only rows with the same measurement model and "
        "sigma. Particle filters: mean ± sd over the seeds.",
    ),
    "mrclam": (
        "Accuracy on UTIAS MRCLAM",
        "UTIAS MRCLAM sub-dataset 6, robots 1-5 (`experiment=mrclam`, see "
        "[the real datasets](../how-to/real-datasets.md)): one noise setting for all robots, "
        "known start at the first ground-truth pose, the odometry calibrated with the preset's "
        "delay and distance scale (`dataset.odometry_delay`, `motion.scale_v`), scored where "
        "Vicon truth exists, no alignment. Particle filters: mean ± sd over the seeds.",
    ),
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(
        prog="python -m eval.accuracy",
        description="Accuracy tables of the PF, EKF and UKF: simulated runs or the real logs.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  python -m eval.accuracy --markdown docs/results/accuracy.md\n"
        "  python -m eval.accuracy --suite e205 --markdown docs/results/accuracy-e205.md\n"
        "  python -m eval.accuracy --suite mrclam --data-root /data --markdown FILE\n"
        "\nexit codes: 0 done, 2 bad arguments or missing data",
    )
    parser.add_argument("--suite", choices=("sim", "e205", "mrclam"), default="sim")
    parser.add_argument(
        "--seeds", type=int, default=None, help="sim: dataset seeds 0..N-1 (3); real: at most N"
    )
    parser.add_argument("--particles", type=int, default=None, help="sim: override every N")
    parser.add_argument("--rows", type=int, default=None, help="only the first N rows")
    parser.add_argument(
        "--data-root",
        type=Path,
        default=Path("../shared/data"),
        help="folder of the real datasets (default: %(default)s)",
    )
    parser.add_argument("--markdown", type=Path, default=None, help="write a results page")
    args = parser.parse_args(argv)
    if (args.seeds is not None and args.seeds < 1) or (
        args.particles is not None and args.particles < 1
    ):
        print("error: --seeds and --particles must be >= 1", file=sys.stderr)
        return 2
    if args.suite == "sim":
        seeds = args.seeds or 3
        variants = VARIANTS[: args.rows] if args.rows else VARIANTS
        lines = table_lines(measure(variants, list(range(seeds)), args.particles))
        title, intro = _INTROS["sim"]
        intro = intro.replace("{S}", ", ".join(str(s) for s in range(seeds)))
    else:
        need = "hmc_e205_pylon_square" if args.suite == "e205" else "MRCLAM_Dataset6"
        if not (args.data_root / need).is_dir():
            print(f"error: {args.data_root / need} is not a folder", file=sys.stderr)
            return 2
        rows = measure_real(args.suite, args.data_root, args.seeds, args.rows)
        lines = real_table_lines(args.suite, rows)
        title, intro = _INTROS[args.suite]
    print("\n".join(lines))
    if args.markdown is not None:
        write_results_page(
            args.markdown, title, command_line("eval.accuracy", argv), [intro], lines
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
