# @package hydra.sweeper.params
# Search space of the Lab 3 IMU motion model for `python -m eval.tune` (docs/how-to/tuning.md):
# the compass variance (the accelerometer variances are a pair, measured in the lab).
motion.yaw_var: tag(log, interval(1.0e-5, 1.0e-2))   # rad^2
