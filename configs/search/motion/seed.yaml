# @package hydra.sweeper.params
# Search space of the report's motion model (eq. 1-2) for `python -m eval.tune`
# (docs/how-to/tuning.md). The speed's spread is fixed by eq. 2 (U(0, 2V)); the compass noise
# is the tunable part.
motion.sigma_yaw: tag(log, interval(0.003, 0.3))   # rad
