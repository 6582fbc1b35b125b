# Resampling scheme (estimators/resampling.py).
_target_: estimators.resampling.residual
name: residual
