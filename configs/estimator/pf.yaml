# The bootstrap particle filter (report, Algorithm 1). Its particle count is the top-level
# `particles`, its parts the `resampler`, `extractor`, `motion` and `measurement` groups; the
# factory builds the compiled or the numpy implementation (docs/explanation/compiled.md).
_target_: estimators.compiled.make_particle_filter
name: pf
# auto: the compiled (numba) engine when every part has a kernel (every built-in model and
# likelihood, the four resamplers, max_weight/mean/subtractive, the recoveries) and every
# pf-block technique that is on has one (pf.regularisation without shrink, pf.resetting: its
# init_fraction always, its resets with the pylon models; kld; tempering; proposal with the
# speed-state motion and the pylon models), else numpy; true: insist (one error line naming
# the part without a kernel); false: the numpy path (any user-written part).
compiled: auto
