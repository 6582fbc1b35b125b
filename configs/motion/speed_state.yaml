# Speed in the state (models/motion.py SpeedStateMotion): state [x, y, yaw, v]; the speed is a
# random walk, the position moves along the compass yaw, yaw = compass + noise.
_target_: models.motion.SpeedStateMotion
name: speed_state
sigma_speed: 0.5     # m/s per sqrt(s), speed random-walk density
sigma_yaw: 0.024     # rad, compass noise (the lab's measured 5.87e-4 rad^2)
sigma_pos: 0.01      # m per sqrt(s), position diffusion (slip, wander)
