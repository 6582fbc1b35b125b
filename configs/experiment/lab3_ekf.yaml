# @package _global_
# The course's Lab 3 EKF as the lab designed it: IMU
# accelerations rotated by the compass yaw and integrated, the compass as a control input, the
# seed's global-frame lidar measurement, the lab's measured variances, dt fixed at 0.1 s,
# start state zeros with covariance identity.  `python -m eval experiment=lab3_ekf`
defaults:
  - override /estimator: ekf
  - override /motion: imu_accel
  - override /measurement: seed
  - override /start: known

motion:
  accel_var: [1.8373, 1.1991]   # (m/s^2)^2
  yaw_var: 5.8709e-4            # rad^2
  fixed_dt: 0.1                 # s, as the lab
measurement:
  sigma: 0.0075                 # m, the lidar's measured noise (Q = 0.0075^2 I)
start:
  pose_std: [1.0, 1.0, 1.0]     # with the motion's extra_var 1: covariance identity
# With `estimator=pf` on these models (a 7.5 mm likelihood, a 7-D state the lidar sees only
# through the position), the PF resets part of its cloud from the lidar reading whenever the
# cloud is inconsistent with it and roughens the cloud after each resampling
# (docs/explanation/pf-robustness.md); the EKF ignores the block.
pf:
  regularisation:
    enabled: true
  resetting:
    reset: true
