# @package _global_
# The better models: speed in the state (motion=speed_state) and the lidar predicted in its own
# frame (measurement=lidar_frame), known start, weighted-mean extraction for the PF. The EKF by
# default; `estimator=ukf` or `estimator=pf` run the other filters on the same settings.
# (With `start=unknown` the PF collapses onto a wrong particle on 2 of 3 simulated runs: the
# 2 cm lidar likelihood is far narrower than the initial cloud's spacing.)
# `python -m eval experiment=speed_lidar dataset=sim`
defaults:
  - override /estimator: ekf
  - override /motion: speed_state
  - override /measurement: lidar_frame
  - override /extractor: mean
  - override /start: known
