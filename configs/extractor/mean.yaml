# Weighted mean of the particles (circular mean for yaw).
name: mean
