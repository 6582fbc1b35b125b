# @package _global_
# One row of the example comparison (examples/README.md): estimator=pf, motion=gaussian_speed.
defaults:
  - override /estimator: pf
  - override /motion: gaussian_speed
