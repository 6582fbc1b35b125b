# Resampling scheme (estimators/resampling.py).
name: multinomial
