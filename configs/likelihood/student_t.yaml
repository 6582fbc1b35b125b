# Robust: a Student-t with `dof` degrees of freedom and the model's noise covariance as scale.
name: student_t
dof: 3.0     # degrees of freedom (smaller: heavier tails)
