# Augmented MCL on the log scale (estimators/recovery.py; Probabilistic Robotics, Table 8.3):
# short- and long-term averages of the update's log-likelihood; while the short-term one is
# more than min_drop nats below the long-term one, each particle is replaced after resampling
# by a random pose (uniform over the expected path's bounding box plus margin, yaw near the
# estimate's) with probability inject_fraction. Recovers a kidnapped robot. Degenerate
# updates re-spread every particle over the box.
name: augmented
alpha_slow: 0.01          # smoothing factor of the long-term average
alpha_fast: 0.1           # smoothing factor of the short-term average
min_drop: 20.0            # nats
inject_fraction: 0.1      # probability that a particle is replaced while lost
spread: [0.5, 0.5, 0.1]   # m, m, rad (the yaw std of random poses)
margin: 1.0               # m
