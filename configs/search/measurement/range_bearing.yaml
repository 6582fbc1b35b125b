# @package hydra.sweeper.params
# Search space of the range-bearing measurement noise for `python -m eval.tune`
# (docs/how-to/tuning.md).
measurement.sigma_range: tag(log, interval(0.02, 1.0))     # m
measurement.sigma_bearing: tag(log, interval(0.005, 0.5))  # rad
