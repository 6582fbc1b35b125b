# Unicycle driven by odometry segments [dt, v, w] (models/odometry.py), integrated once per step.
# Noise variances per segment: distance sigma_v^2 dt + alpha_v^2 |d|; turn sigma_w^2 dt +
# alpha_w^2 |turn| + alpha_vw^2 |d|.
_target_: models.odometry.UnicycleOdometry
name: unicycle
sigma_v: 0.01     # m/sqrt(s)
sigma_w: 0.02     # rad/sqrt(s)
alpha_v: 0.05     # sqrt(m)
alpha_w: 0.1      # sqrt(rad)
alpha_vw: 0.05    # rad/sqrt(m)
scale_v: 1.0      # calibration: the robot moves scale_v * v for a logged v
scale_w: 1.0      # and turns scale_w * w
