# @package hydra.sweeper.params
# Search space of the speed-in-state motion model for `python -m eval.tune` (docs/how-
# to/tuning.md), in the Optuna sweeper's syntax: log-uniform over a factor of 3 either way of
# the model's default, so the tuned values stay near the values the model was set up with and
# cannot run to extremes that fit the training data only.
motion.sigma_speed: tag(log, interval(0.167, 1.5))   # m/s per sqrt(s); default 0.5
motion.sigma_yaw: tag(log, interval(0.008, 0.072))   # rad; default 0.024
motion.sigma_pos: tag(log, interval(0.00333, 0.03))  # m per sqrt(s); default 0.01
