# @package _global_
# The better models: speed in the state (motion=speed_state) and the lidar predicted in its own
# frame (measurement=lidar_frame), with the EKF; `estimator=ukf` or `estimator=pf start=known`
# on the command line run the other filters on the same models.
# `python -m eval experiment=speed_lidar dataset=sim`
defaults:
  - override /estimator: ekf
  - override /motion: speed_state
  - override /measurement: lidar_frame
