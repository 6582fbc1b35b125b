"""Bad configs: a clear one-line error listing the valid choices or range, exit code 2.

Names, keys and types are checked against the parts' signatures before any work starts (no
dataset read); values by the parts' own constructors when they are built (no filter run, no
metrics.json)."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
from clitools import one_error_line, run_many

from eval import wiring
from eval.overrides import OverrideError, check_overrides
from eval.wiring import ConfigError
from models.measurement import SeedPylonMeasurement


def base_cfg() -> dict[str, Any]:
    """The resolved default config (as eval/__main__.py hands it to the runner)."""
    return {
        "dataset": {"name": "csv", "path": None, "max_gap": None},
        "estimator": {"name": "pf"},
        "motion": {"name": "seed", "sigma_yaw": 0.024, "mean_speed": None},
        "measurement": {"name": "seed", "sigma": 0.1, "landmark": None},
        "resampler": {"name": "multinomial"},
        "extractor": {"name": "max_weight"},
        "start": {"kind": "unknown", "margin": 1.0, "yaw_std": 0.0},
        "likelihood": {"name": "gaussian"},
        "recovery": {
            "name": "respread",
            "spread": [0.5, 0.5, 0.1],
            "uniform_fraction": 0.1,
            "margin": 1.0,
        },
        "particles": 1000,
        "seed": 0,
        "resample_threshold": None,
        "output": {"plots": False, "snapshot_every": 50, "progress": False},
    }


def _set(cfg: dict[str, Any], dotted: str, value: Any) -> dict[str, Any]:
    out = copy.deepcopy(cfg)
    node = out
    *head, last = dotted.split(".")
    for part in head:
        node = node[part]
    node[last] = value
    return out


# (dotted key, bad value, substrings of the message): found before the dataset is read.
BAD_VALUES: list[tuple[str, Any, list[str]]] = [
    ("estimator.name", "kalman", ["unknown estimator 'kalman'; valid:", "pf"]),
    ("resampler.name", "magic", ["unknown resampler 'magic'", "systematic"]),
    ("extractor.name", "median", ["unknown extractor 'median'; valid:", "did you mean 'mean'?"]),
    ("motion.name", "bicycle", ["unknown motion 'bicycle'; valid:", "seed"]),
    ("measurement.name", "camera", ["unknown measurement 'camera'; valid:", "seed"]),
    ("dataset.name", "rosbag", ["unknown dataset 'rosbag'; valid:", "csv", "sim"]),
    ("likelihood.name", "cauchy", ["unknown likelihood 'cauchy'", "mixture, student_t"]),
    ("recovery.name", "pray", ["unknown recovery 'pray'", "augmented, none, respread"]),
    ("particles", 0, ["particles must be an integer in [1, 50,000,000]", "got 0"]),
    ("particles", -5, ["particles must be an integer in [1,"]),
    ("particles", 2.5, ["particles must be an integer"]),
    ("particles", True, ["particles must be an integer"]),
    ("particles", 10**12, ["particles must be an integer in [1, 50,000,000]"]),
    ("motion.sigma_yaw", "big", ["motion.sigma_yaw must be a number, got 'big'"]),
    ("motion.sigma_yw", 0.1, ["motion: unknown key 'sigma_yw'", "did you mean 'sigma_yaw'?"]),
    ("measurement.landmark", [1.0], ["measurement.landmark must be a list of 2"]),
    ("resample_threshold", 0, ["resample_threshold must be in (0, 1] or null"]),
    ("resample_threshold", 1.5, ["resample_threshold must be in (0, 1] or null"]),
    ("resample_threshold", -0.2, ["resample_threshold must be in (0, 1] or null"]),
    ("seed", -1, ["seed must be an integer >= 0"]),
    ("start.kind", "maybe", ["unknown start 'maybe'; valid: known, unknown"]),
    ("output.snapshot_every", -3, ["output.snapshot_every must be an integer >= 0"]),
]

# Found by the parts' own constructors, when they are built.
BAD_PART_VALUES: list[tuple[str, Any, list[str]]] = [
    ("measurement.sigma", -0.1, ["measurement.sigma must be > 0 m, got -0.1"]),
    ("motion.sigma_yaw", -1, ["motion.sigma_yaw must be >= 0 rad, got -1"]),
    ("recovery.uniform_fraction", 1.5, ["recovery.uniform_fraction must be in [0, 1]"]),
    ("recovery.spread", [1, 2], ["recovery.spread must be three numbers >= 0"]),
    ("recovery.margin", -1, ["recovery.margin must be a number >= 0"]),
    ("motion.mean_speed", -1.0, ["motion.mean_speed must be >= 0 m/s"]),
    ("estimator.compiled", "fast", ["compiled must be true, false or auto, got 'fast'"]),
]


@pytest.mark.parametrize(("key", "value", "expected"), BAD_VALUES)
def test_validate_config_rejects_with_one_clear_line(
    key: str, value: Any, expected: list[str]
) -> None:
    with pytest.raises(ConfigError) as info:
        wiring.validate_config(_set(base_cfg(), key, value))
    msg = str(info.value)
    assert "\n" not in msg
    for part in expected:
        assert part in msg, (part, msg)


@pytest.mark.parametrize(("key", "value", "expected"), BAD_PART_VALUES)
def test_parts_reject_bad_values_with_one_clear_line(
    key: str, value: Any, expected: list[str], short_episode: Any
) -> None:
    cfg = _set(base_cfg(), key, value)
    wiring.validate_config(cfg)  # the types are right: only the part knows the range
    with pytest.raises(ConfigError) as info:
        wiring.build_estimator(cfg, short_episode)
    msg = str(info.value)
    assert "\n" not in msg
    for part in expected:
        assert part in msg, (part, msg)


def test_validate_config_accepts_the_defaults_and_every_option() -> None:
    wiring.validate_config(base_cfg())
    for name in ("none", "augmented"):
        wiring.validate_config(_set(base_cfg(), "recovery", {"name": name}))
    for lik in (
        {"name": "mixture", "outlier_prob": 0.05, "outlier_radius": 10.0},
        {"name": "student_t", "dof": 3.0},
    ):
        wiring.validate_config(_set(base_cfg(), "likelihood", lik))


@pytest.mark.parametrize(
    ("likelihood", "expected"),
    [
        ({"name": "mixture", "outlier_prob": 0.0}, "outlier_prob must be in (0, 1)"),
        ({"name": "mixture", "outlier_prob": 1.0}, "outlier_prob must be in (0, 1)"),
        ({"name": "mixture", "outlier_radius": -2.0}, "outlier_radius must be > 0"),
        ({"name": "student_t", "dof": 0}, "dof must be > 0"),
        ({"name": "student_t", "kind": "cauchy"}, "unknown option 'cauchy'; valid: mixture,"),
        ({"name": "student_t", "dfo": 3}, "unknown key 'dfo'; valid: dof, kind,"),
        ({"name": "gaussian", "dof": 3}, "unknown key(s) ['dof']"),
    ],
)
def test_bad_likelihood_options(likelihood: dict[str, Any], expected: str) -> None:
    with pytest.raises(ConfigError, match=None) as info:
        wiring.validate_config(_set(base_cfg(), "likelihood", likelihood))
        wiring.build_likelihood(likelihood, SeedPylonMeasurement())
    assert expected in str(info.value)


def test_augmented_recovery_rates_are_ordered() -> None:
    bad = {"name": "augmented", "alpha_slow": 0.5, "alpha_fast": 0.1}
    with pytest.raises(ConfigError, match="0 < alpha_slow < alpha_fast <= 1"):
        wiring.build_recovery(bad, [[0.0, 0.0], [1.0, 1.0]])


def test_memory_estimate_refuses_what_does_not_fit(monkeypatch: pytest.MonkeyPatch) -> None:
    # 1 GB available: 0.8 GB usable; 208 B per pose particle (d = 3) -> about 3.8 M particles.
    monkeypatch.setattr(wiring, "available_memory_bytes", lambda: 10**9)
    assert wiring.particle_memory_bytes(1, 3) == 8 * (6 * 3 + 8)
    wiring.validate_config(_set(base_cfg(), "particles", 3_000_000))
    with pytest.raises(ConfigError) as info:
        wiring.validate_config(_set(base_cfg(), "particles", 5_000_000))
    msg = str(info.value)
    assert "particles=5,000,000 needs about 1.0 GB" in msg
    assert "use at most about 3,846,153 particles" in msg
    # Saved snapshots count too: 22 clouds of (d + 1) float64 per particle.
    assert wiring.particle_memory_bytes(10, 3, 22) == 10 * 208 + 22 * 10 * 32


def test_memory_check_unknown_memory_is_not_an_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(wiring, "available_memory_bytes", lambda: None)
    wiring.check_particle_memory(10**7, 3)


def test_available_memory_is_plausible() -> None:
    avail = wiring.available_memory_bytes()
    assert avail is None or 10**7 < avail < 10**15


def test_bad_expected_path_in_sidecar_is_a_dataset_error(tmp_path: Path) -> None:
    import numpy as np

    from datasets.csv_format import load_csv
    from datasets.types import DatasetError, Scenario

    with pytest.raises(DatasetError, match="at least two"):
        Scenario(landmarks=np.zeros((1, 2)), expected_path=np.zeros((1, 2)), start_pose=np.zeros(3))
    p = tmp_path / "r.csv"
    p.write_text("t,yaw,lidar_x,lidar_y,gps_x,gps_y,accel_x,accel_y\n0,0,1,2,0,0,0,0\n")
    (tmp_path / "r.yaml").write_text("expected_path: [[0, 0]]\n")
    with pytest.raises(DatasetError, match="at least 2 entries"):
        load_csv(p)


# -- command-line overrides (before Hydra composes anything) -------------------------------


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["estimator=kalman"], "unknown estimator 'kalman'; valid: ekf, pf, submission, ukf"),
        (["resampler=magic"], "unknown resampler 'magic'; valid: multinomial, residual,"),
        (["extractor=median"], "unknown extractor 'median'; valid: max_weight, mean,"),
        (["-m", "resampler=systematic,magic"], "unknown resampler 'magic'"),
        (["-m", "extractor=choice(mean,median)"], "unknown extractor 'median'"),
        (["recovery=pray"], "unknown recovery 'pray'; valid: augmented, none, respread"),
        (["partcles=10"], "unknown config key 'partcles'; valid: dataset, estimator,"),
        (["dataset.pathh=x.csv"], "unknown config key 'dataset.pathh' (dataset=default)"),
        (["dataset=sim", "dataset.path=x"], "unknown config key 'dataset.path' (dataset=sim)"),
        (
            ["output.plot=false"],
            "unknown config key 'output.plot'; valid there: animation, animation_every, "
            "diagnostics, plots,",
        ),
        (["particles=[1,"], "bad override"),
        (["grading=default"], "unknown config key 'grading'; valid: dataset, estimator,"),
        (["estimatr=pf"], "unknown config key 'estimatr'; valid: dataset,"),
        (["estimatr=pf"], "did you mean 'estimator'?"),
        (["motion.sigma_yw=1"], "(motion=seed); valid there: _target_, mean_speed, name,"),
        (["experiment=lab4"], "unknown experiment 'lab4'; valid: lab3_ekf, lab4_report,"),
        (["hydra/launcher=jobliib"], "unknown hydra/launcher 'jobliib'; valid: basic,"),
        (["motion=seed", "motion._target_=a.B"], "choose one of them"),
    ],
)
def test_check_overrides(args: list[str], expected: str) -> None:
    with pytest.raises(OverrideError) as info:
        check_overrides(args)
    assert expected in str(info.value)


@pytest.mark.parametrize(
    "args",
    [
        ["estimator=pf", "particles=10", "dataset=sim", "dataset.seed=3"],
        ["-m", "resampler=systematic,stratified", "particles=range(10,30,10)"],
        ["+new_key=1", "~seed", "hydra.run.dir=x", "hydra/launcher=basic"],
        ["--cfg", "job", "start=known", "start.pose_std=[0.1,0.1,0.1]"],
        ["likelihood=mixture", "likelihood.outlier_prob=0.1", "recovery=augmented"],
    ],
)
def test_check_overrides_accepts_valid_command_lines(args: list[str]) -> None:
    check_overrides(args)


def test_a_users_config_dir_adds_options_and_is_checked(tmp_path: Path) -> None:
    (tmp_path / "motion").mkdir()
    (tmp_path / "motion" / "drift.yaml").write_text("_target_: my.Drift\nname: drift\nsigma: 1\n")
    check_overrides(["--config-dir", str(tmp_path), "motion=drift", "motion.sigma=2"])
    with pytest.raises(OverrideError, match=r"unknown motion 'drfit'.*did you mean 'drift'"):
        check_overrides(["--config-dir", str(tmp_path), "motion=drfit"])
    with pytest.raises(OverrideError, match="unknown config key 'anything'"):
        check_overrides(["--config-dir", str(tmp_path), "anything=goes"])


def test_a_replaced_target_replaces_the_groups_keys() -> None:
    assert check_overrides(["motion._target_=my.Drift", "motion.sigma=0.2", "seed=3"]) == [
        "~motion",
        "+motion._target_=my.Drift",
        "+motion.sigma=0.2",
        "seed=3",
        "+motion.name=Drift",
    ]


def test_cli_bad_configs_exit_2_one_line(tmp_path: Path) -> None:
    missing = tmp_path / "missing.csv"  # a name, key or type error comes before the dataset
    cases: list[tuple[list[str], str]] = [
        (
            ["estimator=kalman"],
            "error: unknown estimator 'kalman'; valid: ekf, pf, submission, ukf",
        ),
        (["resampler=magic"], "error: unknown resampler 'magic'; valid: multinomial,"),
        (["extractor=median"], "error: unknown extractor 'median'; valid: max_weight, mean,"),
        (["-m", "resampler=systematic,magic"], "error: unknown resampler 'magic'"),
        (["partcles=10"], "error: unknown config key 'partcles'"),
        (["grading=default"], "error: unknown config key 'grading'"),
        (["particles=0"], "error: particles must be an integer in [1, 50,000,000], got 0"),
        (["particles=many"], "error: particles must be an integer in [1, 50,000,000]"),
        (["motion.sigma_yaw=big"], "error: motion.sigma_yaw must be a number, got 'big'"),
        (["motion._target_=nowhere.Drift"], "motion._target_: cannot import 'nowhere.Drift'"),
        # 1012 saved clouds of 50 M particles (1.6 TB): refused on any machine, before the filter.
        (
            ["dataset=sim", "particles=50000000", "output.snapshot_every=1"],
            "error: particles=50,000,000 needs about",
        ),
        (["resample_threshold=1.5"], "error: resample_threshold must be in (0, 1] or null"),
        (["resample_threshold=0"], "error: resample_threshold must be in (0, 1] or null"),
        (["seed=-4"], "error: seed must be an integer >= 0"),
        (["dataset=sim", "dataset.kidnap_step=99999"], "kidnap_step must be in [1, 1009]"),
        (["dataset=sim", "dataset.lidar_outlier=2"], "lidar_outlier must be in [0, 1]"),
    ]
    # Values only the part knows the range of: checked when it is built, after the data.
    short = ["dataset=sim", "dataset.n_steps=400"]
    cases += [
        ([*short, "measurement.sigma=-0.1"], "error: measurement.sigma must be > 0 m, got -0.1"),
        ([*short, "motion.sigma_yaw=-1"], "error: motion.sigma_yaw must be >= 0 rad, got -1"),
        (
            [*short, "likelihood=mixture", "likelihood.outlier_prob=2"],
            "outlier_prob must be in (0, 1)",
        ),
        ([*short, "recovery=augmented", "recovery.alpha_fast=2"], "alpha_slow < alpha_fast <= 1"),
    ]
    arg_lists = []
    for i, (args, _) in enumerate(cases):
        extra = (
            []
            if any(a.startswith("dataset=") for a in args)
            else ["dataset=csv", f"dataset.path={missing}"]
        )
        run_dir = "hydra.sweep.dir" if "-m" in args else "hydra.run.dir"
        arg_lists.append([*args, *extra, f"{run_dir}={tmp_path / f'run{i}'}", "output.plots=false"])
    for (args, expected), proc in zip(cases, run_many(arg_lists, tmp_path), strict=True):
        assert proc.returncode == 2, (args, proc.returncode, proc.stderr)
        line = one_error_line(proc)
        assert expected in line, (args, line)
        assert "missing.csv" not in line, (args, line)
    assert not list(tmp_path.rglob("metrics.json"))
