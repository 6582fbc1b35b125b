# The bootstrap particle filter (report, Algorithm 1). Its particle count is the top-level
# `particles`, its parts the `resampler`, `extractor`, `motion` and `measurement` groups.
_target_: estimators.compiled.make_particle_filter
name: pf
# auto: the compiled (numba) kernels when every part is built-in (the seed models, the four
# resamplers, max_weight/mean), else numpy; true: insist (error if a part has no kernel);
# false: the numpy path (any user-written model).
compiled: auto
