# @package hydra.sweeper.params
# Search space of the lidar-frame measurement noise for `python -m eval.tune` (docs/how-
# to/tuning.md), in the Optuna sweeper's syntax: log-uniform over a factor of 3 either way of
# the model's default, so the tuned values stay near the values the model was set up with and
# cannot run to extremes that fit the training data only.
measurement.sigma: tag(log, interval(0.0067, 0.06))   # m per lidar axis; default 0.02
