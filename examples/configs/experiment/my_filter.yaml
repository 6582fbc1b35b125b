# @package _global_
# One row of the example comparison (examples/README.md): estimator=my_filter, motion=seed.
defaults:
  - override /estimator: my_filter
  - override /motion: seed
