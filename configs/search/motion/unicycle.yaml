# @package hydra.sweeper.params
# Search space of the unicycle odometry noise for `python -m eval.tune` (docs/how-to/tuning.md),
# in the Optuna sweeper's syntax: log-uniform over a factor of 3 either way of the model's
# default, so the tuned values stay near the values the model was set up with and cannot run to
# extremes that fit the training data only.
motion.sigma_v: tag(log, interval(0.00333, 0.03))   # m/sqrt(s); default 0.01
motion.sigma_w: tag(log, interval(0.00667, 0.06))   # rad/sqrt(s); default 0.02
motion.alpha_v: tag(log, interval(0.0167, 0.15))    # sqrt(m); default 0.05
motion.alpha_w: tag(log, interval(0.0333, 0.3))     # sqrt(rad); default 0.1
motion.alpha_vw: tag(log, interval(0.0167, 0.15))   # rad/sqrt(m); default 0.05
