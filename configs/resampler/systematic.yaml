# Resampling scheme (estimators/resampling.py).
_target_: estimators.resampling.systematic
name: systematic
