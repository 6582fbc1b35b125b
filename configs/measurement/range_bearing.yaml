# Range and bearing to identified landmarks (models/range_bearing.py); rows
# [landmark_index, range, bearing]. Robust likelihood: (1 - eps) Gaussian + eps uniform.
_target_: models.range_bearing.RangeBearingMeasurement
name: range_bearing
sigma_range: 0.15     # m (absorbs per-landmark range biases of ~0.1 m)
sigma_bearing: 0.05   # rad
outlier_prob: 0.01    # eps of the robust mixture (PF); 0 = plain Gaussian
max_range: 10.0       # m, support of the outlier density
gate_nis: 13.8        # chi-square(2) gate on the NIS for Kalman filters (99.9 %)
landmarks: null       # [[x, y], ...]; null = the dataset's landmarks
