# Weighted mean of the particles (circular mean for yaw).
_target_: estimators.extraction.mean
name: mean
