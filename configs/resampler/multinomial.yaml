# Resampling scheme (estimators/resampling.py).
_target_: estimators.resampling.multinomial
name: multinomial
