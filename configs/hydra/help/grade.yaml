# `python -m eval.grade --help`: usage, the grading keys, examples.
app_name: python -m eval.grade
header: |
  ${hydra.help.app_name}: grade students' estimators against a rubric, in sandboxed child
  processes, and write Gradescope results (results.json) and a class report.

  Usage: python -m eval.grade submission=FILE_OR_DIR [rubric=NAME_OR_PATH] [key=value ...]
         python -m eval.grade submissions=CLASS_DIR rubric=NAME_OR_PATH [hydra/launcher=joblib]
footer: |
  Examples:
    python -m eval.grade submission=templates/starter.py        # a student, public tests
    python -m eval.grade submissions=class/ rubric=my_rubric.yaml hydra/launcher=joblib
    python -m eval.grade submission=/autograder/submission rubric=rubric.yaml \
        visible_only=false out=/autograder/results               # Gradescope's run_autograder

  Exit codes: 0 graded (whatever the students' code did), 1 some grading jobs died,
  2 bad input (one line on stderr), 130 interrupted.
  Hydra's own flags: --hydra-help.
template: |
  ${hydra.help.header}
  == Keys (key=value) ==
    submission=FILE|DIR     one submission: a .py file or a folder with __init__.py
    submissions=DIR         a class: one .py file or one subfolder per student
    rubric=default          a rubric name in configs/grading/ or a path to a rubric YAML
    visible_only=null       only the visible tests; null: yes for submission=, no for submissions=
    out=DIR                 output folder; default outputs/grading/<time>
    child_user=USER         run submissions as this user (the grader must be root)
    hydra/launcher=joblib   grade a class in parallel (or submitit_slurm on a cluster)

  ${hydra.help.footer}
