# The seed-scenario simulator, generated in memory: `dataset=sim dataset.seed=3`.
name: sim
seed: 0
n_steps: 1010
dt: 0.1
compass_sigma: 0.024
compass_bias: 0.01
lidar_sigma: 0.0075
lidar_miss: 0.03
gps_sigma: 0.3
gps_offset: 1.0
# How the robot drives: varied (the trajectory is drawn from the seed: speed, stops, wander,
# corner timing) or fixed (the lab's one scripted run, as in the bundled default dataset).
profile: varied
# The map: fixed (clockwise 10 m square from the origin, pylon at the centre) or varied (start
# corner, direction, square size and pylon position drawn from the seed).
layout: fixed
# Robustness scenarios (null / 0: off). Kidnapping: at kidnap_step the robot is teleported by
# kidnap_offset (m). Outliers: with probability lidar_outlier per step the lidar reports a wrong
# detection displaced by a distance uniform in lidar_outlier_range (m).
kidnap_step: null
kidnap_offset: [0.0, 0.0]
lidar_outlier: 0.0
lidar_outlier_range: [1.0, 5.0]
