# The Lab 3 EKF's motion model (models/motion.py ImuAccelMotion): state
# [x_dot, x, y_dot, y, theta_dot, theta, theta_prev]; IMU accelerations rotated into the global
# frame by the compass yaw integrate the velocities, the velocities the position; the compass
# is a control input. Q = G_u R G_u^T with R = diag(accel_var, yaw_var).
_target_: models.motion.ImuAccelMotion
name: imu_accel
accel_var: [1.8373, 1.1991]   # (m/s^2)^2, the lab's measured accelerometer variances (x, y)
yaw_var: 5.8709e-4            # rad^2, the lab's measured compass variance
fixed_dt: null                # s; the lab used 0.1 s throughout; null = the log's time steps
