"""Every config group option names an importable part whose signature accepts its keys, and the
library's defaults are the config's defaults (one source of truth for each default)."""

from __future__ import annotations

import inspect
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

from eval import parts, wiring

GROUPS = (
    "dataset",
    "estimator",
    "motion",
    "measurement",
    "likelihood",
    "recovery",
    "resampler",
    "extractor",
    "start",
)


def _options() -> list[tuple[str, str, dict[str, Any]]]:
    return [(g, o, node) for g in GROUPS for o, node in parts.group_options(g).items()]


def test_every_group_has_its_options() -> None:
    found = {g: sorted(parts.group_options(g)) for g in GROUPS}
    assert found["resampler"] == ["multinomial", "residual", "stratified", "systematic"]
    assert {"pf", "ekf", "ukf", "submission"} <= set(found["estimator"])
    assert found["likelihood"] == ["gaussian", "mixture", "student_t"]
    assert all(found.values()), found


@pytest.mark.parametrize(("group", "option", "node"), _options())
def test_option_targets_accept_their_keys(group: str, option: str, node: dict[str, Any]) -> None:
    fn, params = parts.prepare(group, node)
    if fn is None:  # `_target_: null` builds nothing (no wrapper, no recovery)
        assert params == {}
        return
    supplied = wiring.SUPPLIED.get(group, set())
    params = {k: v for k, v in params.items() if v != "???"}
    if group in ("resampler", "extractor"):
        parts.function(group, node)
    else:
        parts.check_params(fn, params, group, supplied)


def _single_use_options() -> list[tuple[str, str, dict[str, Any]]]:
    uses = Counter((g, n.get("_target_")) for g, _, n in _options())
    return [(g, o, n) for g, o, n in _options() if uses[(g, n.get("_target_"))] == 1]


@pytest.mark.parametrize(("group", "option", "node"), _single_use_options())
def test_library_defaults_equal_the_config_defaults(
    group: str, option: str, node: dict[str, Any]
) -> None:
    """A part built in Python without arguments behaves as the config option does."""
    fn, params = parts.prepare(group, node)
    if fn is None:
        return
    accepted, _ = parts.signature_params(fn)
    for key, value in params.items():
        p = accepted.get(key)
        if p is None or p.default is inspect.Parameter.empty:
            continue  # required
        if value is None and key in wiring.SUPPLIED.get(group, set()):
            continue  # null: the run supplies it (the dataset's landmark, eq. 2's speed)
        default = p.default
        if isinstance(default, tuple):
            default = list(default)
        assert value == default, f"{group}={option}: {key}={value!r}, default {default!r} in {fn}"


def test_seed_measurement_default_sigma_is_the_configs() -> None:
    from models.measurement import SeedPylonMeasurement

    assert SeedPylonMeasurement().sigma == parts.group_options("measurement")["seed"]["sigma"]


def test_model_kinds_are_read_from_the_models() -> None:
    kinds = wiring.model_kinds()
    assert kinds["seed"] == "pylon"
    assert kinds["unicycle"] == kinds["range_bearing"] == "odometry_range_bearing"
    assert {"pf"} <= wiring.PARTICLE_ESTIMATORS
    assert not wiring.PARTICLE_ESTIMATORS & {"ekf", "ukf"}


def test_a_new_resampler_is_one_function_and_one_yaml_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """No registry to edit: the function in the user's module, the option in their folder."""
    from eval import api

    (tmp_path / "my_resampling.py").write_text(
        "import numpy as np\n"
        "CALLS = []\n"
        "def keep_best_half(rng, weights, num_samples):\n"
        "    CALLS.append(num_samples)\n"
        "    best = np.argsort(weights)[::-1][: max(1, num_samples // 2)]\n"
        "    return np.resize(best, num_samples).astype(np.int64)\n"
    )
    (tmp_path / "conf" / "resampler").mkdir(parents=True)
    (tmp_path / "conf" / "resampler" / "best_half.yaml").write_text(
        "_target_: my_resampling.keep_best_half\nname: best_half\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    out = api.run(
        ["resampler=best_half", "particles=40", "dataset=sim", "dataset.n_steps=300"],
        config_dir=tmp_path / "conf",
    )
    import my_resampling  # type: ignore[import-not-found]

    assert out.metrics["resampler"] == "best_half"
    assert out.metrics["pf_path"] == "numpy"  # no kernel for a user's function
    assert my_resampling.CALLS and set(my_resampling.CALLS) == {40}
    assert int(out.steps["resampled"].sum()) == len(my_resampling.CALLS)


@pytest.mark.parametrize(
    "overrides",
    [
        ("estimator=pf", "particles=200"),
        ("experiment=speed_lidar", "estimator=pf", "particles=200", "likelihood=mixture"),
        ("experiment=lab3_ekf", "estimator=ukf"),
        ("estimator=ekf", "recovery=respread"),
    ],
)
def test_flat_nodes_build_the_parts_hydra_instantiate_builds(
    overrides: tuple[str, ...], monkeypatch: pytest.MonkeyPatch
) -> None:
    # build() calls the target itself for a node without a nested _target_; forcing every node
    # through hydra.utils.instantiate must give the same run, number for number
    from eval import api

    sim = ("dataset=sim", "dataset.n_steps=300", "start=known", "output.progress=false")
    direct = api.run([*sim, *overrides])
    monkeypatch.setattr(parts, "_nested_target", lambda value: True)
    via_hydra = api.run([*sim, *overrides])
    for key in ("path_rmse", "ate_rmse", "heading_rmse", "estimator", "motion", "measurement"):
        assert direct.metrics[key] == via_hydra.metrics[key], key
