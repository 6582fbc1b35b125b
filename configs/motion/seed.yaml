# The report's motion model, eq. (1)-(2): speed ~ U(0, 2V), yaw = compass + N(0, sigma_yaw^2).
_target_: models.motion.SeedMotion
name: seed
sigma_yaw: 0.024     # rad (the lab's measured compass variance 5.87e-4 rad^2)
mean_speed: null     # V of eq. (2), m/s; null = expected path length / (time stamps x dt)
