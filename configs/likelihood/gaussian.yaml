# The measurement model's own (Gaussian) likelihood.
name: gaussian
