"""The coursework grading harness: grade students' estimators on hidden data, fairly and safely.

Recommended imports::

    from eval.grading.context import SubmissionContext      # what a submission receives
    from eval.grading.rubric import load_rubric, Rubric      # the instructor's YAML rubric
    from eval.grading.grader import grade_submission         # one student, every test
    from eval.grading.classreport import write_class_outputs # grades.csv and the class report

The command line is ``python -m eval.grade`` (see :mod:`eval.grade` and the documentation's
"Grade a class"). Student code never runs in the grading process: :mod:`eval.grading.sandbox`
starts one child process per test (:mod:`eval.grading.child`) with wall-clock, CPU-time and
memory limits, feeds it one time step at a time over a pipe (:mod:`eval.grading.protocol`) and
scores the estimates it sends back against ground truth that only the parent holds.

Around it, the instructor's workflow (``docs/how-to/grading.md``): :mod:`eval.grading.intake`
(what a class folder holds: files, folders, notebooks via :mod:`eval.grading.notebook`, files
that are not submissions), :mod:`eval.grading.regrade` (skip students nothing changed for),
:mod:`eval.grading.bundle` (the Gradescope autograder zip, run by
:mod:`eval.grading.autograder`) and :mod:`eval.grading.release` (the student kit).
"""

from models.errors import EstimationError


class GradingError(EstimationError):
    """A rubric, a submissions folder or a grading option is invalid (exit code 2)."""
