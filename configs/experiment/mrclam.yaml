# @package _global_
# UTIAS MRCLAM dataset 6 (datasets/mrclam.py): unicycle odometry + range-bearing landmarks, known
# start at the first ground-truth pose; the PF settings of the accuracy results (N = 1000,
# systematic resampling when ESS < N/2, weighted-mean estimate).
#   python -m eval experiment=mrclam dataset.robot=3 [estimator=ekf|ukf] [start=unknown]
defaults:
  - override /dataset: mrclam
  - override /motion: unicycle
  - override /measurement: range_bearing
  - override /resampler: systematic
  - override /extractor: mean
  - override /start: known

dataset:
  root: ../shared/data/MRCLAM_Dataset6   # relative to where you run python -m eval
  # The robots follow their logged odometry (velocity commands) by about 0.18 s and cover 94%
  # of the commanded distance: `python scripts/calibrate_mrclam_odometry.py` measures both
  # against the Vicon truth, per robot; the values here are those of robots 2 and 3 (Robot1
  # and robots 4-5, the tuning recipe's held-out data, were not used to set them).
  odometry_delay: 0.18
motion:
  scale_v: 0.94
particles: 1000
resample_threshold: 0.5
# From an unknown start the PF draws its particles from the first landmark rows (positions on
# the landmark's circle for every heading; docs/explanation/pf-robustness.md). With a known
# start this changes nothing.
# KLD-sampling keeps between `particles` and 10000 particles: an unknown start begins with
# 10000 and keeps many while the belief is spread along the circle (1000 there leave too few
# near the truth); a known start begins with `particles`. It resamples by i.i.d. draws (Fox's
# algorithm), not with the systematic resampler above. (particles > 10000: raise
# pf.kld.max_particles too.) Its histogram bins are 5 cm x 5 cm x 0.05 rad: with the
# calibrated odometry a converged cloud is a few decimetres wide, and 0.1 bins counted it with
# too few particles to converge an unknown start within 30 s on every seed.
pf:
  resetting:
    init_fraction: 1.0
  kld:
    enabled: true
    min_particles: ${particles}
    max_particles: 10000
    bin_size: [0.05, 0.05, 0.05]
