"""Experiment presets resolve to the documented settings (Hydra's compose API, no filter run)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def resolved(*overrides: str) -> dict[str, Any]:
    with initialize_config_dir(config_dir=str(CONFIGS), version_base="1.3"):
        cfg = compose(config_name="config", overrides=list(overrides))
    out = OmegaConf.to_container(cfg, resolve=False)
    assert isinstance(out, dict)
    out.pop("hydra", None)
    return out  # type: ignore[return-value]


def test_lab3_ekf_preset_is_the_labs_design() -> None:
    c = resolved("experiment=lab3_ekf")
    assert c["estimator"]["name"] == "ekf"
    assert c["motion"] == {
        "_target_": "models.motion.ImuAccelMotion",
        "name": "imu_accel",
        "accel_var": [1.8373, 1.1991],
        "yaw_var": 5.8709e-4,
        "fixed_dt": 0.1,
    }
    assert c["measurement"]["name"] == "seed" and c["measurement"]["sigma"] == 0.0075
    assert c["start"] == {
        "_target_": "eval.builtin.start",
        "kind": "known",
        "pose_std": [1.0, 1.0, 1.0],
    }


def test_lab4_report_preset_is_the_default() -> None:
    assert resolved("experiment=lab4_report") == resolved()


def test_presets_can_be_overridden_on_the_command_line() -> None:
    c = resolved("experiment=speed_lidar", "estimator=ukf", "start=unknown")
    assert c["estimator"]["name"] == "ukf" and c["estimator"]["alpha"] == 1.0
    assert c["motion"]["name"] == "speed_state" and c["measurement"]["name"] == "lidar_frame"
    assert c["start"]["kind"] == "unknown" and c["extractor"]["name"] == "mean"


def test_unknown_preset_is_an_error() -> None:
    from hydra.errors import MissingConfigException

    with pytest.raises(MissingConfigException):
        resolved("experiment=nope")
