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
