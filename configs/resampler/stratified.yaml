# Resampling scheme (estimators/resampling.py).
_target_: estimators.resampling.stratified
name: stratified
