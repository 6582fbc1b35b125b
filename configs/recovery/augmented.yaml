# Augmented MCL (Probabilistic Robotics, Table 8.3): short- and long-term averages of the
# measurement likelihood; after each resampling, each particle is replaced by a random pose
# (uniform over the expected path's bounding box plus margin, yaw near the estimate's) with
# probability max(0, 1 - w_fast / w_slow). Recovers a kidnapped robot. Degenerate updates
# re-spread every particle over the box.
name: augmented
alpha_slow: 0.001
alpha_fast: 0.1
spread: [0.5, 0.5, 0.1]   # m, m, rad (the yaw std of random poses)
margin: 1.0               # m
