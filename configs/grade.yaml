# Config of `python -m eval.grade`, the grading harness.
# Student:    python -m eval.grade submission=my_filter.py
# Instructor: python -m eval.grade submissions=DIR rubric=RUBRIC [hydra/launcher=joblib]
submission: null     # one submission: a .py file or a folder with __init__.py
submissions: null    # a folder with one .py file or one subfolder per student
rubric: default      # a rubric name in configs/grading/ or a path to a rubric YAML
visible_only: null   # run only the rubric's visible tests; null: yes for submission=, no for submissions=
out: null            # output folder; null: outputs/grading/<time> (set by the command)
child_user: null     # sandbox=process only: run submissions as this user (the grader must be root)
sandbox: auto        # bwrap (bubblewrap namespaces) | process (plain child) | auto: bwrap where it runs
regrade: changed     # class: skip students whose submission, rubric and project are unchanged; all: regrade everyone
student_index: null  # internal: which student a job of the class sweep grades

defaults:
  - override hydra/help: grade
  - _self_

hydra:
  run:
    dir: ${out}
  sweep:
    dir: ${out}
    subdir: jobs/${hydra.job.num}
  job:
    chdir: false
