# The lidar reading predicted in the lidar frame from the state's pose
# (models/measurement.py LidarFrameMeasurement): h(x) = global_to_lidar(landmark - p, yaw),
# so the lidar informs the yaw as well as the position.
_target_: models.measurement.LidarFrameMeasurement
name: lidar_frame
sigma: 0.02          # m per lidar axis (the lidar's own noise is 0.0075 m)
landmark: null       # [x, y]; null = the dataset's first landmark
