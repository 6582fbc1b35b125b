# @package hydra.sweeper.params
# Search space of the report's lidar likelihood (eq. 3-4) for `python -m eval.tune` (docs/how-
# to/tuning.md), in the Optuna sweeper's syntax: log-uniform over a factor of 3 either way of
# the model's default, so the tuned values stay near the values the model was set up with and
# cannot run to extremes that fit the training data only.
measurement.sigma: tag(log, interval(0.0333, 0.3))   # m per global axis; default 0.1
