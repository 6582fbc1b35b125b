"""python -m eval.tune: arguments, search spaces declared per model, a tiny end-to-end tuning."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from eval import tune
from eval.tune_objective import FAILED, score

REPO = Path(__file__).resolve().parents[1]
pytest.importorskip("hydra_plugins.hydra_optuna_sweeper", reason="the tune extra is absent")


def run_tune(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, "-m", "eval.tune", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )


def test_own_arguments_are_split_from_eval_overrides() -> None:
    a = tune.parse_args(
        [
            "estimator=pf,ekf",
            "experiment=mrclam",
            "train=1,2,3",
            "test=4,5",
            "seeds=range(0,3)",
            "trials=7",
            "particles=500",
        ]
    )
    assert a.estimators == ["pf", "ekf"] and a.train == ["1", "2", "3"] and a.test == ["4", "5"]
    assert a.seeds == [0, 1, 2] and a.trials == 7 and a.test_seeds == list(range(10))
    assert a.overrides == ["experiment=mrclam", "particles=500"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["test=4"], "train= is required"),
        (["train=1,2", "test=2,3"], "train and test share datasets"),
        (["train=1", "test=2", "trials=0"], "trials must be >= 1"),
        (["train=1", "test=2", "objective=rmse"], "objective must be"),
        (["train=1", "test=2", "seeds=a"], "seeds must be integers"),
    ],
)
def test_bad_arguments_raise_one_clear_error(args: list[str], message: str) -> None:
    with pytest.raises(tune.TuneError, match=message) as info:
        tune.parse_args(args)
    assert info.value.exit_code == 2


SEARCH = sorted((REPO / "configs" / "search").glob("*/*.yaml"))


@pytest.mark.parametrize("path", SEARCH, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_every_search_space_names_real_parameters_of_its_model(path: Path) -> None:
    group, option = path.parent.name, path.stem
    model = yaml.safe_load((REPO / "configs" / group / f"{option}.yaml").read_text())
    space = yaml.safe_load(path.read_text())
    assert path.read_text().startswith("# @package hydra.sweeper.params")
    assert space, "an empty search space"
    for key, expr in space.items():
        g, _, name = key.partition(".")
        assert g == group and name in model, f"{key} is not a parameter of {group}={option}"
        m = re.fullmatch(r"tag\(log, interval\(([\d.e-]+), ([\d.e-]+)\)\)", str(expr))
        assert m, f"{key}: {expr}"
        lo, hi = float(m.group(1)), float(m.group(2))
        assert 0 < lo < model[name] < hi, f"{key}: the default {model[name]} lies outside"


def test_search_space_of_the_mrclam_models() -> None:
    space = tune.search_space({"motion": "unicycle", "measurement": "range_bearing"})
    assert set(space) == {
        "motion.sigma_v",
        "motion.sigma_w",
        "motion.alpha_v",
        "motion.alpha_w",
        "motion.alpha_vw",
        "measurement.sigma_range",
        "measurement.sigma_bearing",
    }
    assert tune.search_files({"motion": "unicycle", "measurement": "range_bearing"}) == [
        "+search/motion=unicycle",
        "+search/measurement=range_bearing",
    ]


def test_objective_scores() -> None:
    m = {"ate_rmse": 0.2, "path_rmse": None, "mean_log_likelihood_per_row": -1.5}
    assert score(m, "ate_rmse") == 0.2
    assert math.isnan(score(m, "path_rmse"))
    assert score(m, "nll") == 1.5  # the negative mean predictive log-likelihood
    assert FAILED > 1e3


@pytest.mark.slow
def test_tiny_tuning_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "tune"
    proc = run_tune(
        "estimator=ekf",
        "dataset=sim",
        "dataset.n_steps=300",
        "start=known",
        "train=0",
        "test=5",
        "trials=3",
        "seeds=0",
        "test_seeds=0,1",
        f"out={out}",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    # three trials, each scored on the training dataset and written down
    trials = sorted((out / "ekf" / "search").glob("trial_*/objective.json"))
    assert len(trials) == 3
    values = [json.loads(t.read_text())["mean"] for t in trials]
    best = yaml.safe_load((out / "ekf" / "search" / "optimization_results.yaml").read_text())
    assert best["best_value"] == pytest.approx(min(values))
    # the tuned values lie inside the declared space
    space = tune.search_space({"motion": "seed", "measurement": "seed"})
    for key, value in best["best_params"].items():
        lo, hi = (float(x) for x in re.findall(r"[\d.e-]+", space[key])[-2:])
        assert lo <= value <= hi
    # the preset reruns the tuned configuration: same numbers as its held-out run
    preset = out / "presets" / "experiment" / "tuned_ekf.yaml"
    text = preset.read_text()
    assert text.startswith("# @package _global_")
    rerun = subprocess.run(
        [
            sys.executable,
            "-m",
            "eval",
            "--config-dir",
            str(out / "presets"),
            "experiment=tuned_ekf",
            "dataset.seed=5",
            "output.plots=false",
            f"hydra.run.dir={tmp_path / 'rerun'}",
        ],
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert rerun.returncode == 0, rerun.stderr
    again = json.loads((tmp_path / "rerun" / "metrics.json").read_text())
    held = json.loads((out / "heldout" / "ekf-tuned" / "test0_seed0" / "metrics.json").read_text())
    assert again["ate_rmse"] == held["ate_rmse"]
    # the held-out runs of both configurations, and the reports
    for label in ("ekf-default", "ekf-tuned"):
        assert (out / "heldout" / label / "test0_seed1" / "metrics.json").is_file()
    report = (out / "tune_report.md").read_text()
    assert "## Default against tuned, held-out data" in report
    assert (out / "heldout" / "report.md").is_file()
    # repeating the command keeps the finished held-out runs of an unchanged configuration
    kept = out / "heldout" / "ekf-default" / "test0_seed0" / "metrics.json"
    before = kept.stat().st_mtime_ns
    again_proc = run_tune(
        "estimator=ekf",
        "dataset=sim",
        "dataset.n_steps=300",
        "start=known",
        "train=0",
        "test=5",
        "trials=1",
        "seeds=0",
        "test_seeds=0,1",
        f"out={out}",
        cwd=tmp_path,
    )
    assert again_proc.returncode == 0, again_proc.stderr[-2000:]
    assert kept.stat().st_mtime_ns == before


def test_models_without_a_declared_search_space_have_none() -> None:
    assert tune.search_space({"motion": "no_such_model", "measurement": "nor_this"}) == {}


def test_an_unknown_override_is_one_line_and_exit_2(tmp_path: Path) -> None:
    proc = run_tune(
        "estimator=ekf",
        "dataset=sim",
        "train=0",
        "test=1",
        "trials=1",
        "partcles=3",
        f"out={tmp_path / 'out'}",
        cwd=tmp_path,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "unknown config key 'partcles'" in proc.stderr
