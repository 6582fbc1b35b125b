"""``python -m eval.grade``: grade students' estimators against a rubric (a Hydra app).

Student, on the public (visible) tests of the default rubric::

    python -m eval.grade submission=my_filter.py

Instructor, every student of a folder, in parallel with a Hydra launcher::

    python -m eval.grade submissions=DIR rubric=RUBRIC hydra/launcher=joblib
    python -m eval.grade submissions=DIR rubric=RUBRIC hydra/launcher=submitit_slurm

In class mode the command lists the students (sorted; one ``.py`` file, ``.ipynb`` notebook or
subfolder each; any other file is a student graded ``unsupported_file``) and runs a Hydra
**multirun** over their ``student_index``, so each student is one Hydra job and any launcher
plugin (joblib locally, submitit on SLURM) spreads them out; when the jobs are done it gathers
every ``students/<id>/results.json`` into ``grades.csv`` and the class report. Run again into
the same ``out=``, it skips every student whose submission, rubric and project are unchanged
(:mod:`eval.grading.regrade`); ``regrade=all`` grades everyone again. Exit codes: 0 graded
(whatever the students' code did); 1 some grading jobs died (their students are marked
``missing_results`` and the class outputs are still written); 2 bad input (rubric, folder,
option; one line on stderr); 130 interrupted.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from eval import paths
from models.errors import EstimationError

OUR_KEYS = (
    "submission",
    "submissions",
    "rubric",
    "visible_only",
    "out",
    "student_index",
    "child_user",
    "sandbox",
    "regrade",
)
#: Options that decide where and whom to grade, not how: not part of a grading key.
NOT_GRADING = ("out", "submission", "submissions", "student_index", "regrade")


def _scan(argv: list[str]) -> dict[str, str]:
    found: dict[str, str] = {}
    for tok in argv:
        if "=" in tok and not tok.startswith(("-", "hydra", "+hydra", "~")):
            key, value = tok.split("=", 1)
            key = key.lstrip("+")
            if key in OUR_KEYS:
                found[key] = value.strip("'\"")
    return found


def _truthy(value: Any) -> bool | None:
    if value is None:
        return None
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in ("null", "none", ""):
        return None
    if text in ("true", "1", "yes"):
        return True
    if text in ("false", "0", "no"):
        return False
    from eval.grading import GradingError

    raise GradingError(f"visible_only must be true, false or null, got {value!r}")


@hydra.main(config_path=str(paths.config_dir()), config_name="grade", version_base="1.3")
def grade_job(cfg: DictConfig) -> float:
    """One Hydra job: grade one submission (``submission=``) or student ``student_index``."""
    from eval.grading import regrade
    from eval.grading.grader import grade_submission
    from eval.grading.intake import list_students, prepare, student_id
    from eval.grading.rubric import load_rubric

    plain = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(plain, dict)
    rubric = load_rubric(str(plain["rubric"]))
    out = Path(str(plain["out"]))
    user = plain.get("child_user") or None
    sandbox = str(plain.get("sandbox") or "auto")
    index = plain.get("student_index")
    if index is None:
        visible = _truthy(plain.get("visible_only"))
        if visible is None or visible:
            rubric = rubric.visible_only()
        entry = Path(str(plain["submission"]))
        prep = prepare(entry, out)
        result = grade_submission(
            prep.path,
            rubric,
            out,
            student=student_id(entry),
            problem=prep.problem,
            problem_status=prep.status,
            notes=prep.notes,
            child_user=user,
            sandbox=sandbox,
        )
        from eval.grading.gradescope import summary_text

        print(summary_text(result), end="")
        print(f"  outputs: {out}")
        return result.score
    if _truthy(plain.get("visible_only")):
        rubric = rubric.visible_only()
    students = list_students(Path(str(plain["submissions"])))
    sid, entry = students[int(index)]
    target = out / "students" / sid
    regrade.clear_key(target)
    try:
        prep = prepare(entry, target)
        result = grade_submission(
            prep.path,
            rubric,
            target,
            student=sid,
            problem=prep.problem,
            problem_status=prep.status,
            notes=prep.notes,
            child_user=user,
            sandbox=sandbox,
        )
    except Exception as exc:  # a harness bug must not cost the other students their grades
        result = grade_submission(
            None,
            rubric,
            target,
            student=sid,
            problem=f"internal grading error ({type(exc).__name__}: {exc}); tell the instructor",
            sandbox=sandbox,
        )
    else:
        key = regrade.planned_key(out, sid)
        if key is not None:
            regrade.write_key(target, key)
    print(f"{sid}: {result.score:g} / {result.max_score:g}")
    return result.score


def _calibrate(rubric: Any, sandbox: str) -> None:
    """Measure the reference's CPU time for the tests with a ``cpu_budget`` now (once per
    machine: cached), before any student runs, so parallel jobs all find it cached."""
    from eval.grading.budget import calibrate, is_calibrated

    if any(t.cpu_budget is not None for t in rubric.tests):
        if not is_calibrated(rubric, sandbox):
            print("calibrating CPU budgets with the reference solution ...", file=sys.stderr)
        calibrate(rubric, sandbox)


def _grading_options(args: list[str]) -> dict[str, str]:
    """The options that change how a student is graded: every top-level key of the grading
    config (its default or its override on the command line), except where and whom."""
    defaults = OmegaConf.load(Path(__file__).resolve().parents[1] / "configs" / "grade.yaml")
    options = {str(k): str(v) for k, v in defaults.items() if k != "hydra"}
    for tok in args:
        if "=" in tok and not tok.startswith(("-", "hydra", "+hydra", "~")):
            key, value = tok.split("=", 1)
            options[key.lstrip("+")] = value.strip("'\"")
    return {k: v for k, v in sorted(options.items()) if k not in NOT_GRADING}


def main(argv: list[str] | None = None) -> int:
    from eval.grading import GradingError, regrade
    from eval.grading.grader import check_child_user, check_rubric
    from eval.grading.intake import list_students
    from eval.grading.isolation import resolve_sandbox
    from eval.grading.rubric import load_rubric
    from eval.overrides import check_overrides

    args = list(sys.argv[1:] if argv is None else argv)
    args = [a for a in args if a not in ("-m", "--multirun")]
    try:  # unknown keys, bad types: one line and exit 2 (never Hydra's multi-line error)
        check_overrides(args, config_name="grade")
    except EstimationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    if any(a in ("-h", "--help", "--hydra-help", "--cfg", "-c", "--info") for a in args):
        sys.argv = [sys.argv[0], *args]
        grade_job()
        return 0
    opts = _scan(args)
    try:
        if ("submission" in opts) == ("submissions" in opts):
            raise GradingError(
                "give exactly one of submission=FILE (one student) or submissions=DIR (a class)"
            )
        if "student_index" in opts:
            raise GradingError("student_index is set by the command itself; do not pass it")
        mode = opts.get("regrade", "changed")
        if mode not in regrade.MODES:
            raise GradingError(f"regrade must be one of {', '.join(regrade.MODES)}, got {mode!r}")
        if "regrade" in opts and "submission" in opts:
            raise GradingError("regrade= applies to a class (submissions=DIR), not submission=")
        rubric = load_rubric(opts.get("rubric", "default"))
        visible = _truthy(opts.get("visible_only"))
        if "submission" in opts:
            entry = Path(opts["submission"])
            if not entry.exists():
                raise GradingError(f"{entry}: no such submission file or folder")
            if visible is None or visible:
                rubric = rubric.visible_only()
                if not rubric.tests:
                    raise GradingError("the rubric has no visible tests (try visible_only=false)")
        elif visible:
            rubric = rubric.visible_only()
        check_rubric(rubric)
        user = opts.get("child_user") or None
        check_child_user(user)
        sandbox = opts.get("sandbox") or "auto"
        if user and sandbox == "auto":
            sandbox = "process"
        sandbox = resolve_sandbox(sandbox)
        if user and sandbox == "bwrap":
            raise GradingError("child_user works with sandbox=process only")
        out = Path(opts.get("out") or f"outputs/grading/{time.strftime('%Y-%m-%d_%H-%M-%S')}")
        out = out.resolve()
        extra = [a for a in args if not a.lstrip("+").startswith(("out=", "sandbox="))]
        extra.append(f"sandbox={sandbox}")
        students = [] if "submission" in opts else list_students(Path(opts["submissions"]))
        _calibrate(rubric, sandbox)
        if "submission" in opts:
            sys.argv = [sys.argv[0], *extra, f"out={out}"]
            grade_job()
            return 0
        options = _grading_options(extra)
        keys = {sid: regrade.grading_key(entry, rubric, options) for sid, entry in students}
        todo = [
            i
            for i, (sid, _) in enumerate(students)
            if mode == "all" or not regrade.is_current(out / "students" / sid, keys[sid])
        ]
        regrade.write_plan(out, {students[i][0]: keys[students[i][0]] for i in todo})
        skipped = len(students) - len(todo)
        if skipped:
            print(
                f"{skipped} of {len(students)} student(s) unchanged since their last grading "
                f"in {out} (submission, rubric and project): not graded again (regrade=all "
                "grades them again)"
            )
        sys.argv = [
            sys.argv[0],
            "-m",
            *extra,
            f"out={out}",
            f"student_index={','.join(map(str, todo))}",
        ]
        from eval.grading.classreport import class_summary, write_class_outputs

        failed = ""
        try:
            if todo:
                grade_job()
        except SystemExit as exc:  # Hydra reports a failed job or launcher and exits
            if exc.code not in (0, None):
                failed = f"the multirun exited with code {exc.code}"
        except Exception as exc:  # a launcher or worker died (e.g. a worker was killed)
            failed = f"{type(exc).__name__}: {exc}".splitlines()[0]
        frame = write_class_outputs(out, rubric, [s for s, _ in students])
        print(class_summary(frame, rubric, out))
        if failed:
            missing = sorted(set(frame[frame["status"] == "missing_results"]["student"]))
            print(
                f"error: grading jobs failed ({failed}); {len(missing)} student(s) without "
                f"results are marked missing_results in {out / 'grades.csv'}",
                file=sys.stderr,
            )
            return 1
        return 0
    except EstimationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
