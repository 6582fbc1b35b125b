# @package hydra.sweeper.params
# Search space of the Lab 3 IMU motion model's compass variance (the accelerometer variances are
# a pair, measured in the lab) for `python -m eval.tune` (docs/how-to/tuning.md), in the Optuna
# sweeper's syntax: log-uniform over a factor of 3 either way of the model's default (a factor
# of 9 in the variance), so the tuned values stay near the values the model was set up with and
# cannot run to extremes that fit the training data only.
motion.yaw_var: tag(log, interval(6.52e-5, 5.28e-3))   # rad^2; default 5.8709e-4
