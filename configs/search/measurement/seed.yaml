# @package hydra.sweeper.params
# Search space of the report's lidar likelihood (eq. 3-4) for `python -m eval.tune`
# (docs/how-to/tuning.md).
measurement.sigma: tag(log, interval(0.005, 1.0))   # m per global axis
