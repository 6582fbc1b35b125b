"""``python -m eval.grade``: grade students' estimators against a rubric (a Hydra app).

Student, on the public (visible) tests of the default rubric::

    python -m eval.grade submission=my_filter.py

Instructor, every student of a folder, in parallel with a Hydra launcher::

    python -m eval.grade submissions=DIR rubric=RUBRIC hydra/launcher=joblib
    python -m eval.grade submissions=DIR rubric=RUBRIC hydra/launcher=submitit_slurm

In class mode the command lists the students (sorted; one ``.py`` file or one subfolder each)
and runs a Hydra **multirun** over ``student_index=range(0, N)``, so each student is one Hydra
job and any launcher plugin (joblib locally, submitit on SLURM) spreads them out; when the
jobs are done it gathers every ``students/<id>/results.json`` into ``grades.csv`` and the class
report. Exit codes: 0 graded (whatever the students' code did); 1 some grading jobs died
(their students are marked ``missing_results`` and the class outputs are still written); 2 bad
input (rubric, folder, option; one line on stderr); 130 interrupted.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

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
)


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


@hydra.main(config_path="../configs", config_name="grade", version_base="1.3")
def grade_job(cfg: DictConfig) -> float:
    """One Hydra job: grade one submission (``submission=``) or student ``student_index``."""
    from eval.grading.grader import find_submission, find_submissions, grade_submission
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
        sub, problem = find_submission(entry)
        result = grade_submission(
            sub,
            rubric,
            out,
            student=entry.stem if entry.is_file() else entry.name,
            problem=problem,
            child_user=user,
            sandbox=sandbox,
        )
        from eval.grading.gradescope import summary_text

        print(summary_text(result), end="")
        print(f"  outputs: {out}")
        return result.score
    if _truthy(plain.get("visible_only")):
        rubric = rubric.visible_only()
    students = find_submissions(Path(str(plain["submissions"])))
    sid, entry = students[int(index)]
    sub, problem = find_submission(entry)
    target = out / "students" / sid
    try:
        result = grade_submission(
            sub, rubric, target, student=sid, problem=problem, child_user=user, sandbox=sandbox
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


def main(argv: list[str] | None = None) -> int:
    from eval.grading import GradingError
    from eval.grading.grader import check_child_user, check_rubric, find_submissions
    from eval.grading.isolation import resolve_sandbox
    from eval.grading.rubric import load_rubric

    args = list(sys.argv[1:] if argv is None else argv)
    args = [a for a in args if a not in ("-m", "--multirun")]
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
        students = [] if "submission" in opts else find_submissions(Path(opts["submissions"]))
        _calibrate(rubric, sandbox)
        if "submission" in opts:
            sys.argv = [sys.argv[0], *extra, f"out={out}"]
            grade_job()
            return 0
        sys.argv = [
            sys.argv[0],
            "-m",
            *extra,
            f"out={out}",
            f"student_index=range(0,{len(students)})",
        ]
        from eval.grading.classreport import class_summary, write_class_outputs

        failed = ""
        try:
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
