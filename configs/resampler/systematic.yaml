# Resampling scheme (estimators/resampling.py).
name: systematic
