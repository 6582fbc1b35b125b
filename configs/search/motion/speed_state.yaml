# @package hydra.sweeper.params
# Search space of the speed-in-state motion model for `python -m eval.tune` (docs/how-to/tuning.md).
motion.sigma_speed: tag(log, interval(0.05, 5.0))   # m/s per sqrt(s)
motion.sigma_yaw: tag(log, interval(0.003, 0.3))    # rad
motion.sigma_pos: tag(log, interval(0.001, 0.2))    # m per sqrt(s)
