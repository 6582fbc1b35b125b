# A user's estimator (examples/my_filter.py, make_estimator(context)) as an estimator option:
#   python -m eval --config-dir configs estimator=my_filter
defaults:
  - submission       # configs/estimator/submission.yaml: _target_ eval.submission.load
  - _self_
name: my_filter
path: my_filter.py   # relative to the folder python -m eval runs in
