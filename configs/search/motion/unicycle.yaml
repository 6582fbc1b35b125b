# @package hydra.sweeper.params
# Search space of the unicycle odometry noise for `python -m eval.tune` (docs/how-to/tuning.md),
# in the Optuna sweeper's syntax: one entry per config key, log-uniform around the defaults.
motion.sigma_v: tag(log, interval(0.001, 0.1))    # m/sqrt(s)
motion.sigma_w: tag(log, interval(0.002, 0.2))    # rad/sqrt(s)
motion.alpha_v: tag(log, interval(0.005, 0.5))    # sqrt(m)
motion.alpha_w: tag(log, interval(0.01, 1.0))     # sqrt(rad)
motion.alpha_vw: tag(log, interval(0.005, 0.5))   # rad/sqrt(m)
