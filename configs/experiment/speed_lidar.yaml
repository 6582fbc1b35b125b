# @package _global_
# The better models: speed in the state (motion=speed_state) and the lidar predicted in its own
# frame (measurement=lidar_frame), known start, weighted-mean extraction for the PF. The EKF by
# default; `estimator=ukf` or `estimator=pf` run the other filters on the same settings.
# The 2 cm lidar likelihood is far narrower than the spacing of a cloud spread over the map and
# than the compass's yaw noise at the pylon's range, so the PF draws its particles from the
# first lidar reading at an unknown start, resets part of the cloud whenever it is inconsistent
# with a reading (by 20 nats at one reading, or by 3 nats on average over the last readings:
# on the lab's logs a cloud drifts a few centimetres off the data after a corner and stays
# there), draws each step's particles from the linearised optimal proposal, and roughens the
# cloud after each resampling (docs/explanation/pf-robustness.md).
# `python -m eval experiment=speed_lidar dataset=sim`
defaults:
  - override /estimator: ekf
  - override /motion: speed_state
  - override /measurement: lidar_frame
  - override /extractor: mean
  - override /start: known

pf:
  regularisation:
    enabled: true
    scale: 0.8
  proposal:
    enabled: true
  resetting:
    init_fraction: 1.0
    reset: true
    average_drop: 3.0
