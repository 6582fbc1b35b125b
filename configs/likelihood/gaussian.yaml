# The measurement model's own (Gaussian) likelihood.
_target_: null   # no wrapper: the model's own likelihood
name: gaussian
