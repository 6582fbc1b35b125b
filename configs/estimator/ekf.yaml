# The extended Kalman filter (estimators/ekf.py, on filterpy's ExtendedKalmanFilter), driven by
# the same `motion` and `measurement` models as the PF (their mean, Jacobians and noise).
# `particles`, `resampler`, `extractor` and `resample_threshold` do not apply.
_target_: estimators.ekf.EKF
name: ekf
