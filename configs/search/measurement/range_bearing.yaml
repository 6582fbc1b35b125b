# @package hydra.sweeper.params
# Search space of the range-bearing measurement noise for `python -m eval.tune` (docs/how-
# to/tuning.md), in the Optuna sweeper's syntax: log-uniform over a factor of 3 either way of
# the model's default, so the tuned values stay near the values the model was set up with and
# cannot run to extremes that fit the training data only.
measurement.sigma_range: tag(log, interval(0.05, 0.45))      # m; default 0.15
measurement.sigma_bearing: tag(log, interval(0.0167, 0.15))  # rad; default 0.05
