"""The run's own keys (particles, seed, resample_threshold, evaluation, output) are validated
against typed dataclasses whose defaults are the config's."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
from composed import config

from eval.parts import ConfigError
from eval.settings import (
    KEYS,
    EvaluationSettings,
    OutputSettings,
    RunSettings,
    run_settings,
)


def _defaults(cls: type) -> dict[str, Any]:
    out = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            out[f.name] = f.default
    return out


def test_the_schema_defaults_are_the_configs() -> None:
    cfg = config()
    assert _defaults(OutputSettings) == cfg["output"]
    assert _defaults(EvaluationSettings) == cfg["evaluation"]
    top = _defaults(RunSettings)
    assert {k: cfg[k] for k in top} == top
    assert run_settings(cfg) == RunSettings()
    assert set(KEYS) == {f.name for f in dataclasses.fields(RunSettings)}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"particles": "many"}, "particles must be an integer in [1, 50,000,000], got 'many'"),
        ({"particles": 0}, "particles must be an integer in [1, 50,000,000], got 0"),
        ({"seed": True}, "seed must be an integer >= 0, got True"),
        ({"resample_threshold": 1.5}, "resample_threshold must be in (0, 1] or null, got 1.5"),
        ({"output": {"plots": "yes"}}, "output.plots must be true or false, got 'yes'"),
        ({"output": {"plotz": True}}, "did you mean 'plots'?"),
        ({"output": {"progress": "sometimes"}}, "output.progress: unknown option 'sometimes'"),
        ({"output": {"snapshot_every": -1}}, "output.snapshot_every must be an integer >= 0"),
        ({"evaluation": {"rpe_time": 0.0}}, "evaluation.rpe_time must be > 0, got 0.0"),
        ({"evaluation": {"align": "no"}}, "evaluation.align must be true or false"),
    ],
)
def test_a_bad_value_is_one_line_naming_the_key(change: dict[str, Any], message: str) -> None:
    cfg = {**config(), **change}
    with pytest.raises(ConfigError) as err:
        run_settings(cfg)
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_an_integer_is_a_valid_float_and_null_particles_is_no_particle_count() -> None:
    s = run_settings({"seed": 3, "particles": None, "evaluation": {"rpe_distance": 2}})
    assert s.seed == 3 and s.particles is None and s.evaluation.rpe_distance == 2
    assert s.output == OutputSettings()
