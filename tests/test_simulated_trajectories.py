"""The simulator's true trajectory: drawn from the seed within the lab's envelope (``varied``),
or the lab's one scripted run (``fixed``, the bundled default dataset, bit for bit)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from datasets.csv_format import load_csv
from datasets.simulate import (
    SimConfig,
    _fixed_truth,
    _layout,
    drive_plan,
    fixed_plan,
    planned_truth,
    simulate_episode,
    simulate_table,
    simulate_truth,
)
from datasets.types import DatasetError
from eval.metrics import ate, point_to_polyline, rmse


@pytest.mark.parametrize("n_steps", [1010, 800, 300])
def test_the_general_planner_drives_the_fixed_plan_exactly_like_the_scripted_run(
    n_steps: int,
) -> None:
    cfg = SimConfig(n_steps=n_steps, profile="fixed")
    t, pose, speed = _fixed_truth(cfg)
    t2, pose2, speed2 = planned_truth(cfg, fixed_plan(cfg), _layout(cfg, 0))
    np.testing.assert_array_equal(t, t2)
    np.testing.assert_array_equal(pose, pose2)
    np.testing.assert_array_equal(speed, speed2)


def test_the_fixed_profile_is_the_bundled_default_run() -> None:
    from datasets import DEFAULT_DATASET

    ep = load_csv(DEFAULT_DATASET)
    data, _ = simulate_table(SimConfig(profile="fixed"), seed=0)
    assert ep.truth is not None
    np.testing.assert_allclose(ep.truth[:, 0], data["true_x"], atol=5e-7)
    np.testing.assert_allclose(ep.truth[:, 2], data["true_yaw"], atol=5e-7)


def test_two_seeds_give_two_true_paths_and_one_seed_the_same_path() -> None:
    cfg = SimConfig(n_steps=800)
    a, a2, b = simulate_truth(cfg, 1)[1], simulate_truth(cfg, 1)[1], simulate_truth(cfg, 2)[1]
    np.testing.assert_array_equal(a, a2)
    assert rmse(ate(a, b)) > 0.3  # metres apart on average, not a rounding difference


def test_the_sensor_noise_stream_does_not_depend_on_the_profile() -> None:
    """Same seed: the compass noise (reading - true yaw) is the same draw for both profiles."""
    fixed, _ = simulate_table(SimConfig(n_steps=400, profile="fixed"), seed=9)
    varied, _ = simulate_table(SimConfig(n_steps=400), seed=9)
    assert not np.allclose(fixed["true_x"], varied["true_x"])

    def noise(d: dict[str, np.ndarray]) -> np.ndarray:
        return np.angle(np.exp(1j * (d["yaw"] - d["true_yaw"])))

    np.testing.assert_allclose(noise(fixed), noise(varied), atol=1e-12)


def test_a_measurement_blind_replay_of_the_scripted_run_is_far_from_varied_runs() -> None:
    """The lab's scripted run, replayed on 200 varied runs: at least 0.25 m RMSE on every one,
    and under 0.45 m on fewer than 3% of them (the default rubric's zero-credit lines are
    0.40-0.50 m)."""
    cfg = SimConfig(n_steps=800)
    scripted = _fixed_truth(SimConfig(n_steps=800, profile="fixed"))[1]
    errs = np.array([rmse(ate(scripted, simulate_truth(cfg, s)[1])) for s in range(200)])
    assert errs.min() > 0.25, errs.min()
    assert np.mean(errs < 0.45) < 0.03, np.sort(errs)[:8]


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**63 - 1),
    n_steps=st.integers(300, 1500),
    layout=st.sampled_from(["fixed", "varied"]),
)
def test_every_varied_run_stays_within_the_labs_envelope(
    seed: int, n_steps: int, layout: str
) -> None:
    cfg = SimConfig(n_steps=n_steps, layout=layout)
    data, scenario = simulate_table(cfg, seed)
    pose = np.column_stack([data["true_x"], data["true_y"], data["true_yaw"]])
    path = scenario.expected_path
    assert path is not None and np.all(np.isfinite(pose))
    # Starts at the start pose, ends back at the start corner facing the first side again.
    np.testing.assert_allclose(pose[0], scenario.start_pose, atol=1e-12)
    np.testing.assert_allclose(pose[-1, :2], path[0], atol=1e-9)
    # Never more than the widest wander (2 x 0.05 m) off the square; passes every corner.
    assert point_to_polyline(pose[:, :2], path).max() <= 0.1 + 1e-9
    for corner in path[1:4]:
        assert np.min(np.linalg.norm(pose[:, :2] - corner, axis=1)) < 1e-9
    # Moves forward at a bounded speed: no step longer than 3x eq. (2)'s mean speed.
    step = np.linalg.norm(np.diff(pose[:, :2], axis=0), axis=1)
    mean_speed = scenario.path_length / (n_steps * cfg.dt)
    assert step.max() <= 3.0 * mean_speed * cfg.dt
    # Stands still for the drawn wait before it drives off.
    plan = drive_plan(cfg, seed)
    assert 1.5 <= plan.start_wait <= 4.0
    still = data["t"] < plan.start_wait - 1e-9
    np.testing.assert_allclose(pose[still], np.tile(pose[0], (int(still.sum()), 1)), atol=0)


def test_varied_layouts_cover_every_start_corner_and_both_directions() -> None:
    cfg = SimConfig(layout="varied")
    seen = set()
    for seed in range(60):
        lay = _layout(cfg, seed)
        seen.add((tuple(np.round(lay.route[0] / lay.side, 6)), lay.turn))
        assert 8.0 <= lay.side <= 12.0
        centre = np.array([lay.side / 2, -lay.side / 2])
        assert np.all(np.abs(lay.landmark - centre) <= 0.15 * lay.side + 1e-12)
    assert len(seen) == 8


def test_a_varied_layout_is_the_scenario_of_the_episode() -> None:
    ep = simulate_episode(SimConfig(n_steps=400, layout="varied"), seed=17)
    lay = _layout(SimConfig(n_steps=400, layout="varied"), 17)
    np.testing.assert_array_equal(ep.scenario.expected_path, lay.route)
    np.testing.assert_array_equal(ep.scenario.landmarks, lay.landmark.reshape(1, 2))
    assert ep.truth is not None
    np.testing.assert_allclose(ep.truth[0], ep.scenario.start_pose, atol=1e-12)


@pytest.mark.parametrize("key", ["profile", "layout"])
def test_an_unknown_profile_or_layout_is_one_error(key: str) -> None:
    with pytest.raises(DatasetError, match=f"{key} must be one of fixed, varied"):
        SimConfig(**{key: "scripted"})
