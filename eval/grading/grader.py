"""Grade one submission against a rubric: one child process per test, scores, results files.

Recommended import: ``from eval.grading.grader import grade_submission, find_submissions``.

:func:`grade_submission` never raises for anything a submission does: every fault becomes a
test status and a reason (:mod:`eval.grading.sandbox`). It writes, into ``out_dir``:

* ``results.json``: the Gradescope autograder format (:mod:`eval.grading.gradescope`);
* ``summary.txt``: the same in a few human-readable lines.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from datasets.atomic import atomic_write_text
from datasets.types import Episode
from eval import metrics
from eval.grading import GradingError
from eval.grading.context import SubmissionContext, context_for
from eval.grading.rubric import TRUTH_METRICS, Rubric, TestSpec
from eval.grading.sandbox import ChildRun, Limits, run_in_child
from models.errors import EstimationError

RESULTS_FILE = "results.json"
SUMMARY_FILE = "summary.txt"

_EPISODES: dict[str, Episode] = {}


def episode_for(test: TestSpec) -> Episode:
    """The test's episode (built once per process and dataset config; deterministic)."""
    key = json.dumps(test.dataset, sort_keys=True, default=str)
    if key not in _EPISODES:
        from eval import wiring  # imported here: it pulls in every estimator (filterpy, ...)

        try:
            episode = wiring.build_dataset(dict(test.dataset))
        except EstimationError as exc:
            raise GradingError(f"rubric test {test.number} ({test.name!r}): {exc}") from None
        _EPISODES[key] = episode
    episode = _EPISODES[key]
    if test.metric in TRUTH_METRICS and not episode.has_truth:
        raise GradingError(
            f"rubric test {test.number} ({test.name!r}): metric {test.metric} needs ground "
            f"truth, and {episode.source} has none"
        )
    if test.metric == "path_rmse" and episode.scenario.expected_path is None:
        raise GradingError(
            f"rubric test {test.number} ({test.name!r}): metric path_rmse needs a dataset "
            f"with an expected path (the seed scenario's); {episode.source} has none"
        )
    return episode


def check_rubric(rubric: Rubric) -> None:
    """Build every test's dataset now, so a bad rubric fails before any student runs."""
    for test in rubric.tests:
        episode_for(test)


def metric_value(name: str, poses: np.ndarray, episode: Episode) -> float:
    """The rubric metric ``name`` of ``(T, 3)`` reported poses on ``episode``
    (:data:`eval.metrics.TRAJECTORY_METRICS`; the rubric checked the name and the episode)."""
    value = metrics.trajectory_metric(name, poses, episode)
    assert value is not None  # episode_for checked the test's dataset has the reference
    return value


@dataclass(frozen=True, kw_only=True)
class TestOutcome:
    """The graded result of one rubric test."""

    __test__ = False

    test: TestSpec
    status: str
    reason: str
    value: float | None
    credit: float
    score: float
    run: ChildRun
    dataset: str
    #: a second run of the test gave different estimates (global RNG, time, threads...)
    nondeterministic: bool = False
    cpu_budget_s: float | None = None

    @property
    def passed(self) -> bool:
        return self.status == "ok" and self.credit >= 1.0


@dataclass(frozen=True, kw_only=True)
class StudentResult:
    student: str
    submission: Path
    rubric: Rubric
    outcomes: tuple[TestOutcome, ...]
    wall_s: float
    problem: str = ""  #: a reason no test could run (no submission file found)
    sandbox: str = "process"  #: what ran the children: "bwrap" or "process"
    notes: tuple[str, ...] = ()  #: what the harness changed (IPython lines of a notebook dropped)

    @property
    def score(self) -> float:
        return round(sum(o.score for o in self.outcomes), 4)

    @property
    def max_score(self) -> float:
        return self.rubric.max_score


def make_context(test: TestSpec, episode: Episode) -> SubmissionContext:
    return context_for(
        episode,
        particles=test.particles,
        start=test.start,
        test_name=test.name,
        options=test.options,
    )


def make_prior(test: TestSpec, episode: Episode) -> Any:
    from eval import wiring

    params: dict[str, Any] = {"kind": test.start}
    if test.start == "unknown":
        params["margin"] = test.start_margin
    return wiring.build_prior(params, episode)


def check_child_user(user: str | None) -> None:
    """``child_user`` needs a root grader and an existing user; one clear error otherwise."""
    if not user:
        return
    import os
    import pwd

    if os.geteuid() != 0:
        raise GradingError(f"child_user={user}: switching users needs the grader to run as root")
    try:
        pwd.getpwnam(user)
    except KeyError:
        raise GradingError(f"child_user={user}: no such user on this machine") from None


def limits_for(
    test: TestSpec, rubric: Rubric, *, sandbox: str = "process", child_user: str | None = None
) -> Limits:
    return Limits(
        time_limit=test.time_limit,
        cpu_limit=test.cpu_limit,
        import_time_limit=rubric.import_time_limit,
        memory_mb=test.memory_mb,
        user=child_user,
        sandbox=sandbox,
    )


def run_test(
    submission: Path, test: TestSpec, limits: Limits, *, max_steps: int | None = None
) -> ChildRun:
    """One run of ``submission`` on ``test`` in a child (see :func:`run_in_child`)."""
    episode = episode_for(test)
    return run_in_child(
        submission,
        episode,
        make_context(test, episode),
        make_prior(test, episode),
        test.seed,
        limits,
        max_steps=max_steps,
    )


def grade_test(
    submission: Path,
    test: TestSpec,
    rubric: Rubric,
    child_user: str | None = None,
    *,
    sandbox: str = "process",
    cpu_budget_s: float | None = None,
) -> TestOutcome:
    """Run and score one test. ``cpu_budget_s``: CPU seconds allowed (over: ``over_budget``).
    A second, ``test.repeat_steps``-step run must reproduce the first run's estimates bit for
    bit, else the outcome is flagged ``nondeterministic`` (the score is kept)."""
    episode = episode_for(test)
    limits = limits_for(test, rubric, sandbox=sandbox, child_user=child_user)
    run = run_test(submission, test, limits)
    status, reason = run.status, run.reason
    if run.ok and cpu_budget_s is not None and run.cpu_s is not None and run.cpu_s > cpu_budget_s:
        status = "over_budget"
        reason = (
            f"used {run.cpu_s:.2f} s of CPU time; the budget of this test is "
            f"{cpu_budget_s:.2f} s ({test.cpu_budget:g} x the reference solution's CPU time "
            f"at {test.particles} particles on this machine)"
        )
    nondeterministic = False
    if run.ok and test.repeat_steps > 0:
        m = min(test.repeat_steps, episode.n_steps)
        again = run_test(submission, test, limits, max_steps=m)
        if again.ok or again.status not in ("timeout", "cpu_limit"):  # else: inconclusive
            j = again.steps_done if again.ok else m
            nondeterministic = not (
                again.ok and np.array_equal(again.poses[:j], run.poses[:j], equal_nan=True)
            )
    value: float | None = None
    credit = 0.0
    if status == "ok":
        v = metric_value(test.metric, run.poses, episode)
        value = v if math.isfinite(v) else None
        credit = test.credit(value)
        reason = ""
    score = round(test.points * credit, 4)
    return TestOutcome(
        test=test,
        status=status,
        reason=reason,
        value=value,
        credit=credit,
        score=score,
        run=run,
        dataset=episode.name,
        nondeterministic=nondeterministic,
        cpu_budget_s=cpu_budget_s,
    )


def grade_submission(
    submission: Path | None,
    rubric: Rubric,
    out_dir: Path | None = None,
    *,
    student: str | None = None,
    problem: str = "",
    problem_status: str = "import_error",
    notes: tuple[str, ...] = (),
    child_user: str | None = None,
    sandbox: str | None = None,
    budgets: dict[int, float] | None = None,
) -> StudentResult:
    """Grade ``submission`` on every test of ``rubric``; write results into ``out_dir``.

    ``submission=None`` (with ``problem`` saying why) grades nothing and gives every test
    zero points with that reason (status ``problem_status``), so a student with a broken upload
    still gets a results file. ``notes`` are shown to the student with the results.
    ``child_user``: run the submission as this user (``sandbox="process"`` only).
    ``sandbox``: ``"bwrap"``, ``"process"`` or None/``"auto"`` (bwrap where it runs; see
    :mod:`eval.grading.isolation`). ``budgets``: CPU-second budgets by test number (None:
    calibrated now for the tests that have a ``cpu_budget``; :mod:`eval.grading.budget`).
    The results files are written, atomically, after every process of every test has ended.
    """
    from eval.grading.gradescope import results_json, summary_text
    from eval.grading.isolation import resolve_sandbox

    if child_user and (sandbox or "auto") == "auto":
        sandbox = "process"
    kind = resolve_sandbox(sandbox)
    if child_user and kind == "bwrap":
        raise GradingError(
            "child_user works with sandbox=process only (bubblewrap already keeps the "
            "grader's files and processes out of the submission's reach)"
        )
    if (
        submission is not None
        and budgets is None
        and any(t.cpu_budget is not None for t in rubric.tests)
    ):
        from eval.grading.budget import calibrate

        budgets = calibrate(rubric, kind)
    t0 = time.monotonic()
    outcomes: list[TestOutcome] = []
    for test in rubric.tests:
        if submission is None:
            outcomes.append(_missing(test, problem or "no submission", problem_status))
        else:
            outcomes.append(
                grade_test(
                    submission,
                    test,
                    rubric,
                    child_user,
                    sandbox=kind,
                    cpu_budget_s=(budgets or {}).get(test.number),
                )
            )
    result = StudentResult(
        student=student or (submission.stem if submission else "unknown"),
        submission=submission or Path(),
        rubric=rubric,
        outcomes=tuple(outcomes),
        wall_s=time.monotonic() - t0,
        problem=problem,
        sandbox=kind,
        notes=tuple(notes),
    )
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / SUMMARY_FILE, summary_text(result))
        atomic_write_text(
            out / RESULTS_FILE, json.dumps(results_json(result), indent=2, allow_nan=False) + "\n"
        )
    return result


def _missing(test: TestSpec, problem: str, status: str = "import_error") -> TestOutcome:
    run = ChildRun(
        poses=np.empty((0, 3)),
        covs=np.empty((0, 2, 2)),
        status=status,
        reason=problem,
        steps_done=0,
        wall_s=0.0,
    )
    return TestOutcome(
        test=test,
        status=status,
        reason=problem,
        value=None,
        credit=0.0,
        score=0.0,
        run=run,
        dataset="",
    )


def find_submission(entry: Path) -> tuple[Path | None, str]:
    """The importable submission in a student's entry (a file or a folder), or why there is
    none. A folder is a package if it has ``__init__.py``; otherwise its ``submission.py``, or
    its only ``.py`` file."""
    if entry.is_file():
        if entry.suffix != ".py":
            return None, f"{entry.name} is not a Python file"
        return entry, ""
    if (entry / "__init__.py").is_file():
        return entry, ""
    if (entry / "submission.py").is_file():
        return entry / "submission.py", ""
    files = sorted(p for p in entry.glob("*.py") if not p.name.startswith("."))
    if len(files) == 1:
        return files[0], ""
    if not files:
        return None, "no Python file found in the submission"
    return None, (
        f"{len(files)} Python files and no submission.py or __init__.py: cannot tell which "
        "one to grade"
    )


def find_submissions(folder: Path) -> list[tuple[str, Path]]:
    """``(student id, entry)`` for every student in ``folder``, sorted by id: see
    :func:`eval.grading.intake.list_students` (every file is an entry; hidden names are not)."""
    from eval.grading.intake import list_students

    return list_students(folder)
