# Resampling scheme (estimators/resampling.py).
name: residual
