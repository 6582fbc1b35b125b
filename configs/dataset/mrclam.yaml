# One robot of the UTIAS MRCLAM dataset (datasets/mrclam.py), as a merged event stream:
#   dataset=mrclam dataset.root=../shared/data/MRCLAM_Dataset6 dataset.robot=1 \
#     motion=unicycle measurement=range_bearing start=known
_target_: datasets.sources.mrclam
name: mrclam
root: ???                 # the MRCLAM_Dataset6 folder (Robot1_Odometry.dat, ...)
robot: 1                  # 1..5
max_gap: 0.5              # s, longest time between two steps (blind stretches get empty steps)
truncate_to_truth: true   # stop where the robot's ground truth ends (Robot1: ~772 s)
duration: null            # s, keep only the first seconds (quick runs); null = all
odometry_delay: 0.0       # s, the robot follows its logged odometry by this much (datasets/calibration.py)
