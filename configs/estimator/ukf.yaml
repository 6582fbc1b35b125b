# The unscented Kalman filter (estimators/ukf.py, on filterpy's UnscentedKalmanFilter with
# MerweScaledSigmaPoints), driven by the same `motion` and `measurement` models as the PF.
# `particles`, `resampler`, `extractor` and `resample_threshold` do not apply.
_target_: estimators.ukf.UKF
name: ukf
alpha: 1.0    # sigma-point spread, 0 < alpha <= 1
beta: 2.0     # prior knowledge of the distribution (2 is optimal for a Gaussian)
kappa: 0.0    # secondary scaling; state dimension + kappa must be > 0
