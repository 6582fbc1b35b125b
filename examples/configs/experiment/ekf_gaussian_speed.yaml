# @package _global_
# One row of the example comparison (examples/README.md): estimator=ekf, motion=gaussian_speed.
defaults:
  - override /estimator: ekf
  - override /motion: gaussian_speed
