"""What a Gradescope bundle's ``run_autograder`` runs: ``python -m eval.grading.autograder``.

Options: ``root=`` (default ``/autograder``; the ``PFCOMPARE_AUTOGRADER_ROOT`` environment
variable also sets it), ``rubric=`` (default ``ROOT/source/rubric.yaml``). It grades
``ROOT/submission`` (whatever the student uploaded: a ``.py`` file, a ``.ipynb`` notebook, a
package; the folder rules of :func:`eval.grading.intake.prepare`) on every test of the rubric
and writes ``ROOT/results/results.json``. A results file is written whatever the submission
does, and also when the harness itself fails (zero points and the reason, so the student sees
a message rather than Gradescope's "autograder failed"); the exit code is then 1.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import traceback
from pathlib import Path

from datasets.atomic import atomic_write_text
from eval.grading.packaging import parse_options, run_main

DEFAULT_ROOT = "/autograder"


def _student(root: Path) -> str:
    """The uploader's e-mail from Gradescope's ``submission_metadata.json``, if any."""
    try:
        meta = json.loads((root / "submission_metadata.json").read_text())
        users = meta.get("users") or []
        emails = [str(u["email"]) for u in users if isinstance(u, dict) and u.get("email")]
        return ", ".join(emails) or "submission"
    except (OSError, ValueError, AttributeError, TypeError):
        return "submission"


def grade(root: Path, rubric_path: Path) -> int:
    from eval.grading.grader import check_rubric, grade_submission
    from eval.grading.gradescope import summary_text
    from eval.grading.intake import prepare
    from eval.grading.rubric import load_rubric

    results = root / "results"
    results.mkdir(parents=True, exist_ok=True)
    rubric = load_rubric(rubric_path)
    check_rubric(rubric)
    entry = root / "submission"
    with tempfile.TemporaryDirectory(prefix="pfc-autograder-") as work:
        if entry.is_dir():
            prep = prepare(entry, Path(work))
        else:
            from eval.grading.intake import Prepared

            prep = Prepared(path=None, problem=f"nothing was submitted ({entry} is missing)")
        result = grade_submission(
            prep.path,
            rubric,
            results,
            student=_student(root),
            problem=prep.problem,
            problem_status=prep.status,
            notes=prep.notes,
        )
    print(summary_text(result), end="")
    return 0


def _fallback(root: Path, message: str) -> None:
    """A valid results.json with zero points and ``message`` (the harness failed)."""
    doc = {
        "score": 0.0,
        "output": f"The autograder could not grade this submission: {message}. "
        "Tell the course staff; this is not a problem of your code.",
        "output_format": "text",
        "visibility": "visible",
        "tests": [],
    }
    (root / "results").mkdir(parents=True, exist_ok=True)
    atomic_write_text(root / "results" / "results.json", json.dumps(doc, indent=2) + "\n")


def main(argv: list[str]) -> int:
    env_root = os.environ.get("PFCOMPARE_AUTOGRADER_ROOT") or DEFAULT_ROOT
    opts = parse_options(argv, {"root": env_root, "rubric": ""}, "eval.grading.autograder")
    root = Path(opts["root"])
    rubric = Path(opts["rubric"]) if opts["rubric"] else root / "source" / "rubric.yaml"
    try:
        return grade(root, rubric)
    except Exception as exc:  # the harness or the bundle is broken: still tell the student
        first = f"{type(exc).__name__}: {exc}".splitlines()[0]
        _fallback(root, first)
        print(f"error: {first}", file=sys.stderr)
        traceback.print_exc(file=sys.stderr)
        return 1


if __name__ == "__main__":
    run_main(main)
