# @package hydra.sweeper.params
# Search space of the report's motion model (eq. 1-2; the speed's spread is fixed by eq. 2, U(0,
# 2V), the compass noise is the tunable part) for `python -m eval.tune` (docs/how-to/tuning.md),
# in the Optuna sweeper's syntax: log-uniform over a factor of 3 either way of the model's
# default, so the tuned values stay near the values the model was set up with and cannot run to
# extremes that fit the training data only.
motion.sigma_yaw: tag(log, interval(0.008, 0.072))   # rad; default 0.024
