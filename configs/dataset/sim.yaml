# The seed-scenario simulator, generated in memory: `dataset=sim dataset.seed=3`.
name: sim
seed: 0                # seed of the simulated sensors and motion (not the filter's `seed`)
n_steps: 1010          # time steps (1010 at dt 0.1 s: the 10 m square)
dt: 0.1                # s, time step
compass_sigma: 0.024   # rad, compass noise std
compass_bias: 0.01     # rad, constant compass bias (no model estimates it)
lidar_sigma: 0.0075    # m, lidar noise std per axis
lidar_miss: 0.03       # probability that a step has no lidar detection
gps_sigma: 0.3         # m, GPS noise std per axis
gps_offset: 1.0        # m, length of the GPS's constant offset (random direction)
# How the robot drives: varied (the trajectory is drawn from the seed: speed, stops, wander,
# corner timing) or fixed (the lab's one scripted run, as in the bundled default dataset).
profile: varied
# The map: fixed (clockwise 10 m square from the origin, pylon at the centre) or varied (start
# corner, direction, square size and pylon position drawn from the seed).
layout: fixed
# Robustness scenarios (null / 0: off). Kidnapping: at kidnap_step the robot is teleported by
# kidnap_offset (m). Outliers: with probability lidar_outlier per step the lidar reports a wrong
# detection displaced by a distance uniform in lidar_outlier_range (m).
kidnap_step: null                # step at which the robot is teleported; null: never
kidnap_offset: [0.0, 0.0]        # m, the teleport (x, y)
lidar_outlier: 0.0               # probability per step of a wrong lidar detection
lidar_outlier_range: [1.0, 5.0]  # m, distance of a wrong detection from the true one
