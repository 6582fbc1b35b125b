# Resampling scheme (estimators/resampling.py).
name: stratified
