# A user's motion model (examples/my_models.py) as a config group option of its own:
#   python -m eval --config-dir configs motion=gaussian_speed motion.sigma_speed=0.2
_target_: my_models.GaussianSpeedMotion
name: gaussian_speed
sigma_speed: 0.1     # m/s
sigma_yaw: 0.024     # rad
mean_speed: null     # null: eq. (2) from the dataset, supplied by the run
