"""Hidden tests cannot be passed without the measurements: oracles that replay or re-derive the
public run's truth score no more than a submission that does nothing; the context a submission
gets holds only what a student knows before the run; any dataset the CLI loads can be a test."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from datasets.simulate import SimConfig, simulate_episode
from eval.grading.context import SubmissionContext, canonical_loop, context_for
from eval.grading.grader import StudentResult, check_rubric, grade_submission
from eval.grading.rubric import Rubric, load_rubric, parse_rubric
from tests.conftest import shared_data

SUBMISSIONS = Path(__file__).parent / "submissions"
ORACLES = ("oracle_replay", "oracle_rederive")


def _hidden(rubric: Rubric) -> Rubric:
    return dataclasses.replace(
        rubric, tests=tuple(t for t in rubric.tests if t.visibility != "visible")
    )


@pytest.fixture(scope="module")
def hidden_results() -> dict[str, StudentResult]:
    rubric = _hidden(load_rubric("default"))
    assert len(rubric.tests) == 4
    return {
        name: grade_submission(SUBMISSIONS / f"{name}.py", rubric, student=name)
        for name in (*ORACLES, "do_nothing")
    }


def test_the_oracles_are_perfect_on_the_public_run() -> None:
    """They are real oracles: on the bundled run whose truth students have, ATE 0."""
    public = load_rubric("default").visible_only()
    test = dataclasses.replace(public, tests=public.tests[:1])
    for name in ORACLES:
        r = grade_submission(SUBMISSIONS / f"{name}.py", test, student=name)
        assert r.outcomes[0].status == "ok"
        assert r.outcomes[0].value == pytest.approx(0.0, abs=1e-6), name


@pytest.mark.parametrize("name", ORACLES)
def test_an_oracle_scores_no_more_than_doing_nothing_on_the_hidden_tests(
    hidden_results: dict[str, StudentResult], name: str
) -> None:
    oracle, nothing = hidden_results[name], hidden_results["do_nothing"]
    for o, d in zip(oracle.outcomes, nothing.outcomes, strict=True):
        assert o.status == d.status == "ok", (o.reason, d.reason)
        assert o.score <= d.score, (o.test.name, o.value, d.value)
    assert oracle.score <= nothing.score
    # Not by a hair: every hidden run is at least 0.5 m RMSE from the re-derived one.
    assert min(o.value for o in oracle.outcomes if o.value is not None) > 0.5


def test_canonical_loop_hides_the_start_corner_and_direction() -> None:
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, -1.0], [0.0, -1.0]])
    want = canonical_loop(np.vstack([square, square[:1]]))
    for start in range(4):
        for ring in (np.roll(square, -start, axis=0), np.roll(square[::-1], -start, axis=0)):
            np.testing.assert_array_equal(canonical_loop(np.vstack([ring, ring[:1]])), want)
    np.testing.assert_array_equal(want[0], [0.0, -1.0])  # lowest-left corner first
    # clockwise: negative signed area
    x, y = want[:-1, 0], want[:-1, 1]
    assert np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0
    open_path = np.array([[0.0, 0.0], [3.0, 4.0]])
    np.testing.assert_array_equal(canonical_loop(open_path), open_path)


def test_the_context_gives_the_start_pose_for_a_known_start_only() -> None:
    ep = simulate_episode(SimConfig(n_steps=300, layout="varied"), seed=21)
    known = context_for(ep, particles=50, start="known")
    unknown = context_for(ep, particles=50, start="unknown")
    np.testing.assert_array_equal(known.start_pose, ep.scenario.start_pose)
    np.testing.assert_array_equal(known.expected_path, ep.scenario.expected_path)
    assert np.all(np.isnan(unknown.start_pose))
    np.testing.assert_array_equal(unknown.expected_path, canonical_loop(ep.scenario.expected_path))
    assert known.mean_speed == unknown.mean_speed > 0
    # The message round trip keeps the unknown pose unknown (JSON has no NaN: it is null).
    msg = unknown.to_message()
    assert msg["start_pose"] is None
    back = SubmissionContext.from_message(msg)
    assert np.all(np.isnan(back.start_pose)) and back.kind == "pylon"


def test_a_recorded_run_with_held_out_truth_can_be_a_rubric_test() -> None:
    """MRCLAM (no expected path, range-bearing rows, odometry controls) graded on ATE."""
    root = shared_data("MRCLAM_Dataset6")
    doc = {
        "name": "mrclam",
        "defaults": {"time_limit": 60, "memory_mb": 1024},
        "tests": [
            {
                "name": "robot 1, first 60 s",
                "dataset": {"name": "mrclam", "root": str(root), "robot": 1, "duration": 60.0},
                "start": "known",
                "metric": "ate_rmse",
                "full_credit": 0.1,
                "zero_credit": 2.0,
                "points": 10,
            }
        ],
    }
    rubric = parse_rubric(doc, base=Path.cwd())
    check_rubric(rubric)
    r = grade_submission(SUBMISSIONS / "do_nothing.py", rubric)
    o = r.outcomes[0]
    assert o.status == "ok", o.reason
    assert o.value is not None and 0.0 < o.value < 50.0
    path_doc = {**doc, "tests": [{**doc["tests"][0], "metric": "path_rmse"}]}
    from eval.grading import GradingError

    with pytest.raises(GradingError, match="path_rmse needs a dataset with an expected path"):
        check_rubric(parse_rubric(path_doc, base=Path.cwd()))


def test_a_recorded_runs_context_names_its_sensors() -> None:
    from eval import wiring

    root = shared_data("MRCLAM_Dataset6")
    ep = wiring.build_dataset({"name": "mrclam", "root": str(root), "robot": 1, "duration": 20.0})
    ctx = context_for(ep, particles=10, start="known")
    assert ctx.kind == "odometry_range_bearing"
    assert ctx.control_names == ("dt", "v", "w")
    assert ctx.measurement_names == ("landmark_index", "range", "bearing")
    assert ctx.expected_path.shape == (0, 2) and np.isnan(ctx.mean_speed)
    assert SubmissionContext.from_message(ctx.to_message()).expected_path.shape == (0, 2)
