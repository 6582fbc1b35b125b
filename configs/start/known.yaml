# Known start: every particle at the scenario's start pose.
_target_: eval.builtin.start
kind: known
pose_std: [0.01, 0.01, 0.01]   # initial std (m, m, rad) for Kalman filters
