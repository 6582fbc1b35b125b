# Robust: a Student-t with `dof` degrees of freedom and the model's noise covariance as scale.
_target_: models.robust.RobustMeasurement
name: student_t
kind: student_t
dof: 3.0     # degrees of freedom (smaller: heavier tails)
