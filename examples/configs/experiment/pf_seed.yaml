# @package _global_
# One row of the example comparison (examples/README.md): estimator=pf, motion=seed.
defaults:
  - override /estimator: pf
  - override /motion: seed
