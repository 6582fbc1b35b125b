"""Measure the particle filter's robustness goals over seeds and print a table.

Run ``python -m eval.robustness [--quick] [--only NAME ...] [--jobs 1]``. Each row is one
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

``--quick`` uses fewer seeds (for a smoke test, not for the documented figures).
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


def _sim_seeds(quick: bool) -> tuple[range, range]:
    return (range(2), range(3)) if quick else (range(5), range(10))


def _sim_command(start: str, quick: bool) -> str:
    ds, fs = _sim_seeds(quick)
    return (
        f"experiment=speed_lidar estimator=pf start={start} dataset=sim "
        f"dataset.seed={min(ds)}..{max(ds)} seed={min(fs)}..{max(fs)}"
    )


def scenario_sim_unknown(quick: bool) -> list[Row]:
    ds, fs = _sim_seeds(quick)
    cmd = _sim_command("unknown", quick)
    pf, ekf = sim_runs("unknown", ds, fs)
    ate = [m["ate_rmse"] for m in pf]
    ekf_mean = statistics.fmean(m["ate_rmse"] for m in ekf)
    pf_mean = statistics.fmean(ate)
    return [
        Row("sim-unknown", f"worst ATE {_fmt(max(ate))} m", "<= 0.15 m", max(ate) <= 0.15, cmd),
        Row(
            "sim-unknown",
            f"mean ATE {_fmt(pf_mean)} / EKF {_fmt(ekf_mean)} = {pf_mean / ekf_mean:.3f}x",
            "<= 1.10x",
            pf_mean <= 1.10 * ekf_mean,
            cmd,
        ),
    ]


def scenario_sim_known(quick: bool) -> list[Row]:
    ds, fs = _sim_seeds(quick)
    cmd = _sim_command("known", quick)
    pf, ekf = sim_runs("known", ds, fs)
    ekf_mean = statistics.fmean(m["ate_rmse"] for m in ekf)
    pf_mean = statistics.fmean(m["ate_rmse"] for m in pf)
    inside = [m["nees_in_bounds"] for m in pf]
    ekf_inside = statistics.fmean(m["nees_in_bounds"] for m in ekf)
    return [
        Row(
            "sim-known",
            f"mean ATE {_fmt(pf_mean)} / EKF {_fmt(ekf_mean)} = {pf_mean / ekf_mean:.3f}x",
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


def scenario_lab(quick: bool) -> list[Row]:
    fs = range(3) if quick else range(10)
    rows: list[Row] = []
    for log in LAB_LOGS:
        path = SHARED / "hmc_e205_pylon_square" / log
        if not path.exists():
            rows.append(Row("lab-logs", f"{log}: not found", "-", False, "-"))
            continue
        base = ["experiment=speed_lidar", "dataset=e205", f"dataset.path={path}"]
        ekf = run_metrics([*base, "estimator=ekf"])["path_rmse"]
        pf = [run_metrics([*base, "estimator=pf", f"seed={s}"])["path_rmse"] for s in fs]
        worst = max(pf)
        rows.append(
            Row(
                "lab-logs",
                f"{log[:20]}: PF path RMSE worst {_fmt(worst)}, mean "
                f"{_fmt(statistics.fmean(pf))} / EKF {_fmt(ekf)} = {worst / ekf:.3f}x (worst)",
                "<= 1.10x every seed",
                worst <= 1.10 * ekf,
                f"experiment=speed_lidar estimator=pf dataset=e205 dataset.path=.../{log} "
                f"seed={min(fs)}..{max(fs)}",
            )
        )
    return rows


def scenario_lab3_pf(quick: bool) -> list[Row]:
    fs = range(2) if quick else range(5)
    rows: list[Row] = []
    for log in LAB_LOGS:
        path = SHARED / "hmc_e205_pylon_square" / log
        if not path.exists():
            rows.append(Row("lab3-pf", f"{log}: not found", "-", False, "-"))
            continue
        base = ["experiment=lab3_ekf", "dataset=e205", f"dataset.path={path}"]
        ekf = run_metrics(base)["path_rmse"]
        pf = [run_metrics([*base, "estimator=pf", f"seed={s}"])["path_rmse"] for s in fs]
        worst = max(pf)
        rows.append(
            Row(
                "lab3-pf",
                f"{log[:20]}: PF path RMSE worst {_fmt(worst)}, mean "
                f"{_fmt(statistics.fmean(pf))} / EKF {_fmt(ekf)} = {worst / ekf:.3f}x (worst)",
                "(no goal; EKF for reference)",
                True,
                f"experiment=lab3_ekf estimator=pf dataset=e205 dataset.path=.../{log} "
                f"seed={min(fs)}..{max(fs)}",
            )
        )
    return rows


def scenario_lab4(quick: bool) -> list[Row]:
    fs = range(3) if quick else range(10)
    path = SHARED / "hmc_e205_pylon_square" / LAB_LOGS[0]
    if not path.exists():
        return [Row("lab4-report", f"{LAB_LOGS[0]}: not found", "-", False, "-")]
    base = ["experiment=lab4_report", "dataset=e205", f"dataset.path={path}"]
    pf = [run_metrics([*base, "estimator.compiled=false", f"seed={s}"])["path_rmse"] for s in fs]
    mean, sd = statistics.fmean(pf), statistics.stdev(pf)
    return [
        Row(
            "lab4-report",
            f"path RMSE {_fmt(mean)} +- {_fmt(sd)} (report: 0.2041)",
            "within 0.03 m of 0.2041",
            abs(mean - 0.2041) < 0.03,
            f"experiment=lab4_report dataset=e205 dataset.path=.../{LAB_LOGS[0]} "
            f"estimator.compiled=false seed={min(fs)}..{max(fs)}",
        )
    ]


def scenario_mrclam(quick: bool) -> list[Row]:
    root = SHARED / "MRCLAM_Dataset6"
    if not root.exists():
        return [Row("mrclam", "MRCLAM_Dataset6 not found", "-", False, "-")]
    rows: list[Row] = []
    robots = range(1, 3) if quick else range(1, 6)
    for r in robots:
        base = ["experiment=mrclam", f"dataset.root={root}", f"dataset.robot={r}"]
        pf = run_metrics([*base, "estimator=pf"])["ate_rmse"]
        ekf = run_metrics([*base, "estimator=ekf"])["ate_rmse"]
        goal = "<= EKF" + (" and <= 0.14 m" if r == 1 else "")
        ok = pf <= ekf and (r != 1 or pf <= 0.14)
        rows.append(
            Row(
                "mrclam",
                f"Robot{r}: PF ATE {_fmt(pf)} / EKF {_fmt(ekf)}",
                goal,
                ok,
                f"experiment=mrclam dataset.robot={r} estimator=pf,ekf",
            )
        )
    return rows


def scenario_mrclam_unknown(quick: bool) -> list[Row]:
    root = SHARED / "MRCLAM_Dataset6"
    if not root.exists():
        return [Row("mrclam-unknown", "MRCLAM_Dataset6 not found", "-", False, "-")]
    fs = range(3) if quick else range(10)
    base = ["experiment=mrclam", f"dataset.root={root}", "dataset.robot=1", "start=unknown"]
    conv = [run_metrics([*base, "estimator=pf", f"seed={s}"])["converged_after_s"] for s in fs]
    worst = max(c if np.isfinite(c) else np.inf for c in conv)
    return [
        Row(
            "mrclam-unknown",
            "Robot1 converged after (s): "
            + ", ".join("never" if not np.isfinite(c) else f"{c:.1f}" for c in conv),
            "<= 30 s every seed",
            worst <= 30.0,
            f"experiment=mrclam dataset.robot=1 start=unknown estimator=pf "
            f"seed={min(fs)}..{max(fs)}",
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


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m eval.robustness", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--quick", action="store_true", help="fewer seeds (a smoke test)")
    ap.add_argument("--only", nargs="*", choices=sorted(SCENARIOS), help="scenarios to run")
    args = ap.parse_args(argv)
    rows: list[Row] = []
    for name in args.only or list(SCENARIOS):
        new = SCENARIOS[name](args.quick)
        rows.extend(new)
        for r in new:
            print(
                f"{r.scenario}: {r.figure} (goal {r.goal}: {'met' if r.ok else 'NOT met'})",
                file=sys.stderr,
                flush=True,
            )
    print(format_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
