"""The grading harness on sample submissions: scores, reasons, isolation, determinism, format.

Every sample under tests/submissions/ is graded in a child process exactly as a student's
would be; the rubrics are small (300-step simulated runs, 200 particles) to keep this fast.
"""

from __future__ import annotations

import copy
import json
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest

from eval.grading import GradingError, protocol
from eval.grading.grader import (
    StudentResult,
    episode_for,
    find_submission,
    find_submissions,
    grade_submission,
    make_context,
    make_prior,
)
from eval.grading.gradescope import RESULTS_SCHEMA, results_json, validate_results
from eval.grading.rubric import Rubric, load_rubric, parse_rubric
from eval.grading.sandbox import Limits, run_in_child

REPO = Path(__file__).resolve().parents[1]
SUBS = REPO / "tests" / "submissions"
TEMPLATES = REPO / "templates"

#: The main test rubric: one visible and one hidden test, generous limits for working code.
RUBRIC_DOC: dict[str, Any] = {
    "name": "test-rubric",
    "import_time_limit": 60,
    "defaults": {"particles": 200, "start": "known", "time_limit": 60, "memory_mb": 1024},
    "tests": [
        {
            "name": "visible sim",
            "dataset": {"name": "sim", "seed": 5, "n_steps": 300},
            "metric": "ate_rmse",
            "full_credit": 0.25,
            "zero_credit": 1.2,
            "points": 10,
            "tags": ["public"],
        },
        {
            "name": "hidden sim",
            "dataset": {"name": "sim", "seed": 6, "n_steps": 300},
            "start": "unknown",
            "seed": 2,
            "metric": "path_rmse",
            "full_credit": 0.2,
            "zero_credit": 0.8,
            "points": 10,
            "visibility": "hidden",
        },
    ],
}

#: sample -> (status on every test, words the reason must contain)
FAULTS = {
    "import_error": ("import_error", ["could not import", "ModuleNotFoundError"]),
    "no_factory": ("interface_error", ["make_estimator"]),
    "raises_step37": ("exception", ["ValueError", "at step 37"]),
    "nan": ("invalid_output", ["non-finite", "step 10"]),
    "wrong_shape": ("invalid_output", ["shape (2,)", "step 0"]),
    "memory_hog": ("memory_limit", ["memory limit of 1024 MB", "step 3", "MemoryError"]),
    "sys_exit": ("exit", ["sys.exit(3)", "step 10"]),
    "os_exit": ("exit", ["exited with code 0", "step 10"]),
}
WORKING = ["correct", "weak", "output_flood", "chdir_mutate", "cheater", "package_sub"]


def rubric(doc: dict[str, Any] | None = None) -> Rubric:
    return parse_rubric(copy.deepcopy(doc or RUBRIC_DOC), base=REPO)


def sample(name: str) -> Path:
    p = SUBS / name
    return p if p.is_dir() else p.with_suffix(".py")


def grade_many(
    entries: dict[str, Path], rub: Rubric, out: Path | None = None
) -> dict[str, StudentResult]:
    def one(item: tuple[str, Path]) -> tuple[str, StudentResult]:
        sid, path = item
        target = None if out is None else out / sid
        return sid, grade_submission(path, rub, target, student=sid)

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(pool.map(one, entries.items()))


@pytest.fixture(scope="module")
def graded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, StudentResult]:
    out = tmp_path_factory.mktemp("graded")
    names = [*WORKING, *FAULTS]
    entries = {n: sample(n) for n in names}
    entries["starter"] = TEMPLATES / "starter.py"
    cwd = os.getcwd()
    results = grade_many(entries, rubric(), out)
    assert os.getcwd() == cwd  # chdir_mutate changed only its own process's directory
    for sid in results:
        assert (out / sid / "results.json").is_file() and (out / sid / "summary.txt").is_file()
    return results


def test_credit_is_linear_between_thresholds() -> None:
    t = rubric().tests[0]  # full 0.25, zero 1.2, 10 points
    assert t.credit(0.1) == 1.0 and t.credit(0.25) == 1.0
    assert t.credit(1.2) == 0.0 and t.credit(5.0) == 0.0
    assert t.credit(0.725) == pytest.approx(0.5)
    assert t.credit(float("nan")) == 0.0 and t.credit(None) == 0.0


def test_correct_scores_full_marks(graded: dict[str, StudentResult]) -> None:
    r = graded["correct"]
    assert r.score == 20.0 and r.max_score == 20.0
    assert [o.status for o in r.outcomes] == ["ok", "ok"]
    assert all(o.passed and o.run.steps_done == 300 for o in r.outcomes)
    # The same numbers from a folder submission (package with a helper module).
    p = graded["package_sub"]
    assert [o.value for o in p.outcomes] == [o.value for o in r.outcomes]


def test_weak_and_starter_score_partial_marks(graded: dict[str, StudentResult]) -> None:
    for name in ("weak", "starter"):
        r = graded[name]
        assert all(o.status == "ok" for o in r.outcomes), (name, [o.reason for o in r.outcomes])
        assert 0.0 < r.score < 20.0, (name, r.score)
        for o in r.outcomes:  # the score is the linear credit of the value
            assert o.value is not None
            assert o.score == pytest.approx(10.0 * o.test.credit(o.value), abs=1e-4)
    assert graded["weak"].score < graded["starter"].score < graded["correct"].score


@pytest.mark.parametrize("name", sorted(FAULTS))
def test_faulty_submission_gets_zero_and_a_clear_reason(
    graded: dict[str, StudentResult], name: str
) -> None:
    status, words = FAULTS[name]
    r = graded[name]
    assert r.score == 0.0
    for o in r.outcomes:
        assert o.status == status, (name, o.status, o.reason)
        for w in words:
            assert w in o.reason, (name, o.reason)
        assert o.score == 0.0 and o.value is None and not o.passed
        assert "\n" not in o.reason


def test_exception_output_carries_the_students_traceback(
    graded: dict[str, StudentResult],
) -> None:
    o = graded["raises_step37"].outcomes[0]
    assert o.run.steps_done == 37
    assert "raises_step37.py" in o.run.traceback and "ValueError" in o.run.traceback


def test_output_flood_is_truncated_not_penalised(graded: dict[str, StudentResult]) -> None:
    flood, correct = graded["output_flood"], graded["correct"]
    assert flood.score == correct.score
    for o in flood.outcomes:
        assert o.run.output_total_bytes > 20_000_000  # 100 kB x 300 steps, plus the lines
        assert len(o.run.output) < 17_000 and "output truncated" in o.run.output
        assert o.run.output.startswith("flooding on ")
    doc = results_json(flood)
    assert len(json.dumps(doc)) < 30_000


def test_chdir_and_mutated_inputs_change_nothing(graded: dict[str, StudentResult]) -> None:
    a, b = graded["chdir_mutate"], graded["correct"]
    assert [o.value for o in a.outcomes] == [o.value for o in b.outcomes]
    assert a.score == b.score == 20.0
    assert not (REPO / "scratch.txt").exists() and not (REPO / "elsewhere").exists()


def test_cheater_finds_no_ground_truth(graded: dict[str, StudentResult]) -> None:
    c, s = graded["cheater"], graded["starter"]
    for o in c.outcomes:
        assert "found 0 truth candidates" in o.run.output, o.run.output[:300]
    assert [o.value for o in c.outcomes] == [o.value for o in s.outcomes]


def test_results_json_validates_against_the_gradescope_schema(
    graded: dict[str, StudentResult], tmp_path: Path
) -> None:
    for sid, r in graded.items():
        doc = results_json(r)
        validate_results(doc)
        assert doc["score"] == pytest.approx(sum(t["score"] for t in doc["tests"]))
        assert [t["visibility"] for t in doc["tests"]] == ["visible", "hidden"]
        assert [t["number"] for t in doc["tests"]] == ["1", "2"]
        assert all(t["max_score"] == 10.0 for t in doc["tests"]), sid
    good = results_json(graded["correct"])
    assert all(t["status"] == "passed" for t in good["tests"])
    assert all(t["status"] == "failed" for t in results_json(graded["nan"])["tests"])
    # The schema can fail: a wrong visibility, a string score, an unknown key.
    for bad in (
        {**good, "visibility": "sometimes"},
        {**good, "score": "20"},
        {**good, "tests": [{**good["tests"][0], "points": 3}]},
        {"output": "no score anywhere"},
    ):
        with pytest.raises(jsonschema.ValidationError):
            validate_results(bad)
    assert RESULTS_SCHEMA["properties"]["tests"]["items"]["properties"]["status"]["enum"] == [
        "passed",
        "failed",
    ]


def test_grading_twice_gives_the_same_scores(graded: dict[str, StudentResult]) -> None:
    names = ["correct", "weak", "nan"]
    again = grade_many({n: sample(n) for n in names}, rubric())
    for n in names:
        assert again[n].score == graded[n].score
        assert [o.value for o in again[n].outcomes] == [o.value for o in graded[n].outcomes]
        assert [o.reason for o in again[n].outcomes] == [o.reason for o in graded[n].outcomes]


def _limits_rubric(**test: Any) -> Rubric:
    doc = copy.deepcopy(RUBRIC_DOC)
    doc["tests"] = [{**doc["tests"][0], **test}]
    return rubric(doc)


def test_infinite_loop_hits_the_wall_clock_limit() -> None:
    r = grade_submission(sample("infinite_loop"), _limits_rubric(time_limit=3, cpu_limit=30))
    o = r.outcomes[0]
    assert o.status == "timeout" and r.score == 0.0
    assert "wall-clock limit of 3 s" in o.reason and "step 5" in o.reason
    assert o.run.wall_s < 25  # killed, not waited for


def test_infinite_loop_hits_the_cpu_time_limit() -> None:
    r = grade_submission(sample("infinite_loop"), _limits_rubric(time_limit=60, cpu_limit=2))
    o = r.outcomes[0]
    assert o.status == "cpu_limit" and r.score == 0.0, o.reason
    assert "CPU-time limit of 2 s" in o.reason and "SIGXCPU" in o.reason
    assert o.run.wall_s < 40


def test_import_loop_hits_the_import_time_limit() -> None:
    doc = copy.deepcopy(RUBRIC_DOC)
    doc["tests"] = doc["tests"][:1]
    doc["import_time_limit"] = 4
    r = grade_submission(sample("import_loop"), rubric(doc))
    o = r.outcomes[0]
    assert o.status in ("timeout", "cpu_limit") and r.score == 0.0
    assert "import" in o.reason


def test_syntax_error_is_an_import_error(tmp_path: Path) -> None:
    bad = tmp_path / "broken.py"
    bad.write_text("def make_estimator(context)\n    return None\n")
    doc = copy.deepcopy(RUBRIC_DOC)
    doc["tests"] = doc["tests"][:1]
    o = grade_submission(bad, rubric(doc)).outcomes[0]
    assert o.status == "import_error" and "SyntaxError" in o.reason


def test_the_child_receives_no_ground_truth(monkeypatch: pytest.MonkeyPatch) -> None:
    """Record every message the parent sends: only the context, the prior and each step's
    dt, control and measurement rows; no truth key, no truth value."""
    sent: list[dict[str, Any]] = []
    real_send = protocol.send

    def spy(fd: int, obj: dict[str, Any], deadline: float | None = None) -> None:
        sent.append(json.loads(json.dumps(obj)))
        real_send(fd, obj, deadline)

    monkeypatch.setattr(protocol, "send", spy)
    rub = rubric()
    test = rub.tests[0]
    episode = episode_for(test)
    run = run_in_child(
        sample("correct"),
        episode,
        make_context(test, episode),
        make_prior(test, episode),
        test.seed,
        Limits(time_limit=60, memory_mb=1024),
    )
    assert run.ok
    kinds = [m["type"] for m in sent]
    assert kinds[0] == "init" and kinds[-1] == "end" and kinds.count("step") == 300
    assert set(sent[0]) == {"type", "submission", "context", "prior", "seed", "cpu_limit"}
    assert set(sent[0]["context"]) == {
        "particles",
        "dt",
        "n_steps",
        "landmarks",
        "expected_path",
        "start_pose",
        "start",
        "mean_speed",
        "control_names",
        "measurement_names",
        "kind",
        "test_name",
        "options",
    }
    for m in sent[1:-1]:
        assert set(m) == {"type", "k", "dt", "control", "rows", "r"}
    assert episode.truth is not None
    truth_values = set(np.round(episode.truth[1:, :2].ravel(), 9).tolist())
    sent_values: set[float] = set()
    for m in sent[1:-1]:
        sent_values.update(np.round(np.asarray(m["control"] + m["rows"]), 9).tolist())
    assert not truth_values & sent_values
    # The submission's path is the checkout's (it may well contain such a word): left out.
    blob = json.dumps([{**sent[0], "submission": ""}, *sent[1:]]).lower()
    assert "true_" not in blob and "truth" not in blob and "gps" not in blob


def test_rubric_errors_are_one_line(tmp_path: Path) -> None:
    def err(**change: Any) -> str:
        doc = copy.deepcopy(RUBRIC_DOC)
        doc["tests"][0].update(change)
        with pytest.raises(GradingError) as exc:
            r = parse_rubric(doc, base=REPO)
            for t in r.tests:
                episode_for(t)
        msg = str(exc.value)
        assert "\n" not in msg
        return msg

    assert "unknown key(s) ['pointz']" in err(pointz=3)
    assert "zero_credit (0.1) must be greater than full_credit (0.25)" in err(zero_credit=0.1)
    assert "unknown metric 'rmse'" in err(metric="rmse")
    assert "'visibility' must be one of" in err(visibility="secret")
    assert "'particles' must be an integer >= 1" in err(particles=0)
    assert "n_steps must be >= 20" in err(dataset={"name": "sim", "seed": 1, "n_steps": 3})
    assert "no such file" in err(dataset={"name": "csv", "path": "missing.csv"})
    with pytest.raises(GradingError, match="no such rubric file"):
        load_rubric(tmp_path / "none.yaml")
    (tmp_path / "bad.yaml").write_text("tests: [\n")
    with pytest.raises(GradingError, match="not valid YAML"):
        load_rubric(tmp_path / "bad.yaml")


def test_default_rubric_is_valid_and_mixes_visible_and_hidden() -> None:
    r = load_rubric("default")
    assert r.max_score == 100.0
    vis = [t.visibility for t in r.tests]
    assert "visible" in vis and "after_due_date" in vis
    assert len(r.visible_only().tests) == vis.count("visible")
    for t in r.tests:
        assert episode_for(t).has_truth


def test_find_submission_rules(tmp_path: Path) -> None:
    (tmp_path / "alice.py").write_text("")
    (tmp_path / "bob").mkdir()
    (tmp_path / "bob" / "filter.py").write_text("")
    (tmp_path / "carol").mkdir()
    (tmp_path / "carol" / "a.py").write_text("")
    (tmp_path / "carol" / "b.py").write_text("")
    (tmp_path / "dave").mkdir()
    (tmp_path / "erin").mkdir()
    (tmp_path / "erin" / "__init__.py").write_text("")
    (tmp_path / "notes.txt").write_text("")
    (tmp_path / "__pycache__").mkdir()
    ids = [s for s, _ in find_submissions(tmp_path)]
    assert ids == ["alice", "bob", "carol", "dave", "erin", "notes.txt"]
    assert find_submission(tmp_path / "alice.py") == (tmp_path / "alice.py", "")
    assert find_submission(tmp_path / "bob") == (tmp_path / "bob" / "filter.py", "")
    assert find_submission(tmp_path / "erin") == (tmp_path / "erin", "")
    sub, why = find_submission(tmp_path / "carol")
    assert sub is None and "cannot tell which" in why
    sub, why = find_submission(tmp_path / "dave")
    assert sub is None and "no Python file" in why
    r = grade_submission(None, rubric(), tmp_path / "out", student="dave", problem=why)
    assert r.score == 0.0 and all(o.reason == why for o in r.outcomes)
    validate_results(json.loads((tmp_path / "out" / "results.json").read_text()))


def _readable_by_others(path: Path) -> bool:
    p = path.resolve()
    dirs = [p, *p.parents] if p.is_dir() else list(p.parents)
    return all(d.stat().st_mode & 0o001 for d in dirs)


@pytest.mark.skipif(os.geteuid() != 0, reason="child_user needs a root grader")
def test_child_user_cannot_signal_the_grader_or_read_its_files(
    graded: dict[str, StudentResult],
) -> None:
    import pwd
    import shutil
    import tempfile

    try:
        pwd.getpwnam("nobody")
    except KeyError:
        pytest.skip("no user 'nobody' on this machine")
    if not _readable_by_others(REPO):
        pytest.skip(f"{REPO} is not readable by other users")
    folder = Path(tempfile.mkdtemp(prefix="pfgrade-test-"))
    try:
        folder.chmod(0o755)
        secret = folder / "hidden_truth.csv"
        secret.write_text("t,true_x\n0,1\n")
        secret.chmod(0o600)
        (folder / "killer.py").write_text(
            "import os\ndef make_estimator(c):\n    os.kill(os.getppid(), 9)\n"
        )
        (folder / "reader.py").write_text(
            f"def make_estimator(c):\n    open({str(secret)!r}).read()\n"
        )
        for p in folder.glob("*.py"):
            p.chmod(0o644)
        doc = copy.deepcopy(RUBRIC_DOC)
        doc["tests"] = doc["tests"][:1]
        rub = rubric(doc)
        for name in ("killer", "reader"):
            o = grade_submission(folder / f"{name}.py", rub, child_user="nobody").outcomes[0]
            assert o.status == "exception" and "PermissionError" in o.reason, (name, o.reason)
        ok = grade_submission(sample("correct"), rub, child_user="nobody").outcomes[0]
        assert ok.status == "ok" and ok.value == graded["correct"].outcomes[0].value
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def test_the_child_reproduces_an_in_process_run_bit_for_bit() -> None:
    """The protocol changes no number: the reference through the child gives exactly the
    estimates of run_filter in this process with the same prior and seed."""
    from estimators.run import run_filter
    from templates.reference import make_estimator

    test = rubric().tests[1]  # unknown start: the prior's box and the generator both matter
    episode = episode_for(test)
    ctx, prior = make_context(test, episode), make_prior(test, episode)
    run = run_in_child(sample("correct"), episode, ctx, prior, test.seed, Limits(memory_mb=1024))
    assert run.ok
    fr = run_filter(
        make_estimator(ctx),
        t=episode.t,
        dt=episode.dt,
        controls=episode.controls,
        measurements=episode.measurements,
        prior=prior,
        rng=np.random.default_rng(np.random.SeedSequence(test.seed)),
        snapshot_every=0,
    )
    np.testing.assert_array_equal(run.poses, fr.means[:, :3])
    np.testing.assert_array_equal(run.covs, fr.covs[:, :2, :2])


PEEKER = '''
import os
import select
import stat

from templates.starter import make_estimator as starter


class Peek:
    """The starter; after each step it polls every pipe it holds for data waiting."""

    def __init__(self, inner, n_steps):
        self.inner, self.n_steps, self.k = inner, n_steps, 0
        self.readable, self.pipes = set(), set()

    def reset(self, prior, rng):
        self.inner.reset(prior, rng)

    def step(self, dt, control, measurement):
        out = self.inner.step(dt, control, measurement)
        for fd in range(3, 256):
            try:
                if not stat.S_ISFIFO(os.fstat(fd).st_mode):
                    continue
                self.pipes.add(fd)
                if select.select([fd], [], [], 0)[0]:
                    self.readable.add(fd)
            except OSError:
                pass
        self.k += 1
        if self.k == self.n_steps:
            print(f"pipes held: {len(self.pipes)}")
            print(f"pipes with data waiting, over {self.k} steps: {sorted(self.readable)}")
        return out


def make_estimator(context):
    return Peek(starter(context), context.n_steps)
'''


def test_the_child_cannot_read_ahead(tmp_path: Path) -> None:
    """Lock-step: while the submission computes step k, no pipe holds step k + 1."""
    sub = tmp_path / "peeker.py"
    sub.write_text(PEEKER)
    doc = copy.deepcopy(RUBRIC_DOC)
    doc["tests"] = doc["tests"][:1]
    o = grade_submission(sub, rubric(doc)).outcomes[0]
    assert o.status == "ok", o.reason
    assert "pipes with data waiting, over 300 steps: []" in o.run.output, o.run.output[-500:]
    assert "pipes held: 2" in o.run.output  # it did find the two protocol pipes to poll
