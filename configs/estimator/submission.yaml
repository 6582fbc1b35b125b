# A student's submission as an estimator (eval/submission.py): the file (or folder) at `path`
# defines make_estimator(context), the grading interface (templates/starter.py); it is built
# with the context the grader gives (particle budget = the top-level `particles`, the map, dt,
# n_steps, eq. (2)'s mean speed, the start kind). Trusted local code: `python -m eval.grade` is
# the sandbox for untrusted code.
#   python -m eval estimator=submission estimator.path=templates/starter.py
_target_: eval.submission.load
name: submission
path: ???    # the submission: a .py file, or a folder with __init__.py
