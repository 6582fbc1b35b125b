"""Measure the particle filter's robustness goals over seeds and print a table.

Run ``python -m eval.robustness [--quick] [--only NAME ...] [--seeds A..B] [--data-seeds A..B]
[--markdown FILE]``. Each row is one
scenario: a config (Hydra overrides, exactly what ``python -m eval`` takes) run over datasets and
filter seeds, the PF beside the EKF on the *same* episodes. Runs happen in this process (the
episode is built once per dataset, nothing is written to disk); the metrics are those of
``metrics.json`` (:func:`eval.runner.summarize`).

Scenarios (``--only`` takes these names):

* ``sim-unknown``: ``experiment=speed_lidar estimator=pf start=unknown`` on ``dataset=sim
  dataset.seed=0..4`` x filter seeds 0-9, 1000 particles, the EKF on the same episodes: the
  worst and the mean ATE (against the EKF's mean).
* ``sim-known``: the same with a known start: the mean ATE, and the PF's position NEES inside
  the two-sided 95 % bounds (fraction of steps: mean over runs and the worst run).
* ``lab-logs``: the lab's two real logs (``dataset=e205``), ``experiment=speed_lidar
  estimator=pf`` seeds 0-9: each seed's path RMSE against the EKF's on the same log.
* ``lab3-pf``: ``experiment=lab3_ekf estimator=pf`` on the two logs, seeds 0-4, beside the EKF.
* ``lab4-report``: ``experiment=lab4_report`` (the defaults, every technique off) on run
  16_59_7, seeds 0-9, numpy path: the report's filter, unchanged.
* ``mrclam``: ``experiment=mrclam`` robots 1-5, the PF (seed 0) against the EKF.
* ``mrclam-unknown``: Robot1, ``start=unknown``, seeds 0-9: time to converge (error under
  0.5 m for 10 s).

``--quick`` uses fewer seeds (for a smoke test, not for the documented figures). ``--seeds A..B``
replaces every scenario's filter seeds (e.g. ``10..19``: seeds no setting was chosen on) and
``--data-seeds A..B`` the simulated runs' dataset seeds; ``--pf KEY=VALUE ...`` adds overrides
to every PF run (to measure a variant: ``--pf pf.resetting.average_drop=null``).
``--markdown FILE`` writes the table as a results page (command, date, machine;
:mod:`eval.resultsdoc`). Exit codes: 0 done (whether or not the goals are met; the table
says), 2 bad arguments.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from datasets.types import Episode
from estimators.run import run_filter
from eval import runner, wiring
from eval.resultsdoc import command_line, write_results_page

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
LAB_LOGS = ("2020_2_26__16_59_7_filtered.csv", "2020_2_26__17_21_59_filtered.csv")
SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def compose(overrides: Sequence[str]) -> dict[str, Any]:
    """The resolved config of ``python -m eval OVERRIDES`` as a plain dict (no run)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
        cfg = hydra_compose(config_name="config", overrides=list(overrides))
    out = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(out, dict)
    out.pop("hydra", None)
    return out  # type: ignore[return-value]


_EPISODES: dict[str, Episode] = {}


def run_metrics(overrides: Sequence[str], keep_steps: bool = False) -> dict[str, Any]:
    """``metrics.json`` of one run of ``overrides`` (episodes cached by dataset config);
    ``keep_steps`` adds the ``steps.csv`` table under ``"_steps"``."""
    cfg = compose([*overrides, "output.plots=false"])
    wiring.validate_config(cfg)
    key = repr(sorted(cfg["dataset"].items()))
    if key not in _EPISODES:
        _EPISODES[key] = wiring.build_dataset(dict(cfg["dataset"]))
    episode = _EPISODES[key]
    estimator = wiring.build_estimator(cfg, episode)
    prior = wiring.build_prior(dict(cfg["start"]), episode)
    fr = run_filter(
        estimator,
        t=episode.t,
        dt=episode.dt,
        controls=episode.controls,
        measurements=episode.measurements,
        prior=prior,
        rng=runner.make_rng(cfg["seed"]),
        snapshot_every=0,
    )
    m, steps = runner.summarize(cfg, episode, fr, estimator.state_space.pose_indices)
    if keep_steps:
        m["_steps"] = steps
    return m


@dataclass(frozen=True)
class Options:
    """Which seeds the scenarios run: ``quick`` (fewer), or explicit filter / dataset seeds."""

    quick: bool = False
    seeds: range | None = None
    data_seeds: range | None = None
    pf: tuple[str, ...] = ()

    def filter_seeds(self, full: int, quick: int) -> range:
        """The filter seeds: ``seeds`` if given, else ``0..full-1`` (``0..quick-1`` quick)."""
        if self.seeds is not None:
            return self.seeds
        return range(quick) if self.quick else range(full)


def seed_range(text: str) -> range:
    """``"A..B"`` (or one integer ``"A"``) as ``range(A, B + 1)``; ``ValueError`` otherwise."""
    lo, sep, hi = text.partition("..")
    a, b = int(lo), int(hi) if sep else int(lo)
    if a < 0 or b < a:
        raise ValueError(f"expected A..B with 0 <= A <= B, got {text!r}")
    return range(a, b + 1)


def _span(seeds: range) -> str:
    return f"{seeds[0]}..{seeds[-1]}" if len(seeds) > 1 else f"{seeds[0]}"


@dataclass
class Row:
    """One line of the table: what was measured, the figure, the goal, whether it holds."""

    scenario: str
    figure: str
    goal: str
    ok: bool
    command: str


def _fmt(x: float) -> str:
    return f"{x:.4f}"


def sim_runs(
    start: str, data_seeds: Iterable[int], filter_seeds: Iterable[int], extra: Sequence[str] = ()
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """PF runs over data x filter seeds and the EKF once per data seed."""
    pf: list[dict[str, Any]] = []
    ekf: list[dict[str, Any]] = []
    fseeds = list(filter_seeds)
    for ds in data_seeds:
        base = ["experiment=speed_lidar", "dataset=sim", f"dataset.seed={ds}", f"start={start}"]
        ekf.append(run_metrics([*base, "estimator=ekf"]))
        for fs in fseeds:
            pf.append(run_metrics([*base, "estimator=pf", "particles=1000", f"seed={fs}", *extra]))
    return pf, ekf


def _sim_seeds(opts: Options) -> tuple[range, range]:
    ds = opts.data_seeds or (range(2) if opts.quick else range(5))
    return ds, opts.filter_seeds(10, 3)


def _sim_command(start: str, opts: Options) -> str:
    ds, fs = _sim_seeds(opts)
    return (
        f"experiment=speed_lidar estimator=pf start={start} dataset=sim "
        f"dataset.seed={_span(ds)} seed={_span(fs)}"
    )


def scenario_sim_unknown(opts: Options) -> list[Row]:
    ds, fs = _sim_seeds(opts)
    cmd = _sim_command("unknown", opts)
    pf, ekf = sim_runs("unknown", ds, fs, opts.pf)
    ate = [m["ate_rmse"] for m in pf]
    ekf_mean = statistics.fmean(m["ate_rmse"] for m in ekf)
    pf_mean = statistics.fmean(ate)
    worst = int(np.argmax(ate))
    where = f"dataset.seed={ds[worst // len(fs)]} seed={fs[worst % len(fs)]}"
    return [
        Row(
            "sim-unknown",
            f"worst ATE {_fmt(max(ate))} m ({where}); "
            f"{sum(a <= 0.15 for a in ate)} of {len(ate)} runs <= 0.15 m",
            "<= 0.15 m",
            max(ate) <= 0.15,
            cmd,
        ),
        Row(
            "sim-unknown",
            f"mean ATE {_fmt(pf_mean)} / EKF {_fmt(ekf_mean)} = {pf_mean / ekf_mean:.3f}x",
            "<= 1.10x",
            pf_mean <= 1.10 * ekf_mean,
            cmd,
        ),
    ]


def scenario_sim_known(opts: Options) -> list[Row]:
    ds, fs = _sim_seeds(opts)
    cmd = _sim_command("known", opts)
    pf, ekf = sim_runs("known", ds, fs, opts.pf)
    ekf_mean = statistics.fmean(m["ate_rmse"] for m in ekf)
    pf_mean = statistics.fmean(m["ate_rmse"] for m in pf)
    inside = [m["nees_in_bounds"] for m in pf]
    ekf_inside = statistics.fmean(m["nees_in_bounds"] for m in ekf)
    resets = [int(m.get("recoveries") or 0) for m in pf]
    return [
        Row(
            "sim-known",
            f"mean ATE {_fmt(pf_mean)} / EKF {_fmt(ekf_mean)} = {pf_mean / ekf_mean:.3f}x; "
            f"resets per run (the models are right: none needed) mean "
            f"{statistics.fmean(resets):.2f}, most {max(resets)}",
            "<= 1.05x",
            pf_mean <= 1.05 * ekf_mean,
            cmd,
        ),
        Row(
            "sim-nees",
            f"PF NEES in 95% bounds: mean {statistics.fmean(inside):.3f}, worst run "
            f"{min(inside):.3f} (EKF mean {ekf_inside:.3f})",
            ">= 0.80 of steps",
            statistics.fmean(inside) >= 0.80,
            cmd,
        ),
    ]


def scenario_lab(opts: Options) -> list[Row]:
    fs = opts.filter_seeds(10, 3)
    rows: list[Row] = []
    for log in LAB_LOGS:
        path = SHARED / "hmc_e205_pylon_square" / log
        if not path.exists():
            rows.append(Row("lab-logs", f"{log}: not found", "-", False, "-"))
            continue
        base = ["experiment=speed_lidar", "dataset=e205", f"dataset.path={path}"]
        ekf = run_metrics([*base, "estimator=ekf"])["path_rmse"]
        pf = [run_metrics([*base, "estimator=pf", f"seed={s}", *opts.pf])["path_rmse"] for s in fs]
        worst = max(pf)
        rows.append(
            Row(
                "lab-logs",
                f"{_log_name(log)}: PF path RMSE worst {_fmt(worst)}, mean "
                f"{_fmt(statistics.fmean(pf))} / EKF {_fmt(ekf)} = {worst / ekf:.3f}x (worst); "
                f"per seed {', '.join(f'{v / ekf:.3f}' for v in pf)}x",
                "<= 1.10x every seed",
                worst <= 1.10 * ekf,
                f"experiment=speed_lidar estimator=pf dataset=e205 dataset.path=.../{log} "
                f"seed={_span(fs)}",
            )
        )
    return rows


def _log_name(log: str) -> str:
    """A lab log's name without the common suffix (``2020_2_26__16_59_7``)."""
    return Path(log).stem.removesuffix("_filtered")


def scenario_lab3_pf(opts: Options) -> list[Row]:
    fs = opts.filter_seeds(5, 2)
    rows: list[Row] = []
    for log in LAB_LOGS:
        path = SHARED / "hmc_e205_pylon_square" / log
        if not path.exists():
            rows.append(Row("lab3-pf", f"{log}: not found", "-", False, "-"))
            continue
        base = ["experiment=lab3_ekf", "dataset=e205", f"dataset.path={path}"]
        ekf = run_metrics(base)["path_rmse"]
        pf = [run_metrics([*base, "estimator=pf", f"seed={s}", *opts.pf])["path_rmse"] for s in fs]
        worst = max(pf)
        rows.append(
            Row(
                "lab3-pf",
                f"{_log_name(log)}: PF path RMSE worst {_fmt(worst)}, mean "
                f"{_fmt(statistics.fmean(pf))} / EKF {_fmt(ekf)} = {worst / ekf:.3f}x (worst)",
                "(no goal; EKF for reference)",
                True,
                f"experiment=lab3_ekf estimator=pf dataset=e205 dataset.path=.../{log} "
                f"seed={_span(fs)}",
            )
        )
    return rows


def scenario_lab4(opts: Options) -> list[Row]:
    fs = opts.filter_seeds(10, 3)
    path = SHARED / "hmc_e205_pylon_square" / LAB_LOGS[0]
    if not path.exists():
        return [Row("lab4-report", f"{LAB_LOGS[0]}: not found", "-", False, "-")]
    base = ["experiment=lab4_report", "dataset=e205", f"dataset.path={path}"]
    pf = [
        run_metrics([*base, "estimator.compiled=false", f"seed={s}", *opts.pf])["path_rmse"]
        for s in fs
    ]
    mean, sd = statistics.fmean(pf), (statistics.stdev(pf) if len(pf) > 1 else 0.0)
    return [
        Row(
            "lab4-report",
            f"path RMSE {_fmt(mean)} +- {_fmt(sd)} (report: 0.2041)",
            "within 0.03 m of 0.2041",
            abs(mean - 0.2041) < 0.03,
            f"experiment=lab4_report dataset=e205 dataset.path=.../{LAB_LOGS[0]} "
            f"estimator.compiled=false seed={_span(fs)}",
        )
    ]


def scenario_mrclam(opts: Options) -> list[Row]:
    root = SHARED / "MRCLAM_Dataset6"
    if not root.exists():
        return [Row("mrclam", "MRCLAM_Dataset6 not found", "-", False, "-")]
    rows: list[Row] = []
    robots = range(1, 3) if opts.quick else range(1, 6)
    fs = opts.filter_seeds(10, 3)
    for r in robots:
        base = ["experiment=mrclam", f"dataset.root={root}", f"dataset.robot={r}"]
        pf = [run_metrics([*base, "estimator=pf", f"seed={s}", *opts.pf])["ate_rmse"] for s in fs]
        ekf = run_metrics([*base, "estimator=ekf"])["ate_rmse"]
        # Every seed at or below the EKF; Robot1's 0.14 m on the mean over the seeds (a
        # seed's ATE spreads by about 0.005 m around it).
        goal = "<= EKF every seed" + ("; mean <= 0.14 m" if r == 1 else "")
        worst, mean = max(pf), statistics.fmean(pf)
        ok = worst <= ekf and (r != 1 or mean <= 0.14)
        rows.append(
            Row(
                "mrclam",
                f"Robot{r}: PF ATE mean {_fmt(mean)}, worst {_fmt(worst)} / EKF {_fmt(ekf)}",
                goal,
                ok,
                f"experiment=mrclam dataset.robot={r} estimator=pf,ekf seed={_span(fs)}",
            )
        )
    return rows


def scenario_mrclam_unknown(opts: Options) -> list[Row]:
    root = SHARED / "MRCLAM_Dataset6"
    if not root.exists():
        return [Row("mrclam-unknown", "MRCLAM_Dataset6 not found", "-", False, "-")]
    fs = opts.filter_seeds(10, 3)
    base = ["experiment=mrclam", f"dataset.root={root}", "dataset.robot=1", "start=unknown"]
    conv = [
        run_metrics([*base, "estimator=pf", f"seed={s}", *opts.pf])["converged_after_s"] for s in fs
    ]
    worst = max(c if np.isfinite(c) else np.inf for c in conv)
    return [
        Row(
            "mrclam-unknown",
            "Robot1 converged after (s): "
            + ", ".join("never" if not np.isfinite(c) else f"{c:.1f}" for c in conv)
            + f"; {sum(bool(np.isfinite(c) and c <= 30.0) for c in conv)} of {len(conv)} "
            "within 30 s",
            "<= 30 s every seed",
            worst <= 30.0,
            f"experiment=mrclam dataset.robot=1 start=unknown estimator=pf seed={_span(fs)}",
        )
    ]


SCENARIOS = {
    "sim-unknown": scenario_sim_unknown,
    "sim-known": scenario_sim_known,
    "lab-logs": scenario_lab,
    "lab3-pf": scenario_lab3_pf,
    "lab4-report": scenario_lab4,
    "mrclam": scenario_mrclam,
    "mrclam-unknown": scenario_mrclam_unknown,
}


def format_table(rows: Sequence[Row]) -> str:
    """A Markdown table of the rows."""
    lines = [
        "| scenario | measured | goal | met | command (`python -m eval ...`) |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.scenario} | {r.figure} | {r.goal} | {'yes' if r.ok else 'NO'} | `{r.command}` |"
        )
    return "\n".join(lines)


PAGE_TITLE = "Particle filter robustness goals"
PAGE_INTRO = (
    "Each row runs one goal of the particle filter's robustness techniques "
    "([how they work](../explanation/pf-robustness.md)) over its seeds, the PF beside the EKF "
    "on the same episodes, 1000 particles. The last column is the `python -m eval` "
    "configuration of the row; `dataset.path=...` is a log of `hmc_e205_pylon_square`."
)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(
        prog="python -m eval.robustness",
        description=__doc__.split("\n")[0],
        epilog="exit codes: 0 done (the table says which goals are met), 2 bad arguments",
    )
    ap.add_argument("--quick", action="store_true", help="fewer seeds (a smoke test)")
    ap.add_argument("--only", nargs="*", choices=sorted(SCENARIOS), help="scenarios to run")
    ap.add_argument("--seeds", default=None, help="filter seeds A..B of every scenario")
    ap.add_argument("--data-seeds", default=None, help="dataset seeds A..B of the simulated runs")
    ap.add_argument("--pf", nargs="*", default=[], help="extra overrides of every PF run")
    ap.add_argument("--markdown", type=Path, default=None, help="write a results page")
    args = ap.parse_args(argv)
    try:
        opts = Options(
            quick=args.quick,
            seeds=None if args.seeds is None else seed_range(args.seeds),
            data_seeds=None if args.data_seeds is None else seed_range(args.data_seeds),
            pf=tuple(args.pf),
        )
    except ValueError as exc:
        print(f"error: --seeds/--data-seeds: {exc}", file=sys.stderr)
        return 2
    rows: list[Row] = []
    for name in args.only or list(SCENARIOS):
        new = SCENARIOS[name](opts)
        for r in new:
            if opts.pf and r.command != "-":
                r.command = " ".join([r.command, *opts.pf])
        rows.extend(new)
        for r in new:
            print(
                f"{r.scenario}: {r.figure} (goal {r.goal}: {'met' if r.ok else 'NOT met'})",
                file=sys.stderr,
                flush=True,
            )
    table = format_table(rows)
    print(table)
    if args.markdown is not None:
        seeds = [
            f"{what} {text}"
            for what, text in (("filter seeds", args.seeds), ("dataset seeds", args.data_seeds))
            if text is not None
        ]
        write_results_page(
            args.markdown,
            PAGE_TITLE + (f" ({', '.join(seeds)})" if seeds else ""),
            command_line("eval.robustness", argv),
            [PAGE_INTRO],
            table.splitlines(),
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
