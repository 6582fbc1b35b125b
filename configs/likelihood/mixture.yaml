# Robust: (1 - outlier_prob) x Gaussian + outlier_prob x uniform over a disc of outlier_radius
# in the measurement space (wrong detections). Changes particle weights only (not the EKF/UKF).
name: mixture
outlier_prob: 0.05     # probability that a reading is a wrong detection
outlier_radius: 10.0   # m
