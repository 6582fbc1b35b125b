# @package hydra.sweeper.params
# Search space of the lidar-frame measurement noise for `python -m eval.tune`
# (docs/how-to/tuning.md).
measurement.sigma: tag(log, interval(0.003, 0.5))   # m per lidar axis
