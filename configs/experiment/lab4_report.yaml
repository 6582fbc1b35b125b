# @package _global_
# The lab report's particle filter (Algorithm 1): the seed's models (eq. 1-4), 1000 particles,
# multinomial resampling after every update, max-weight extraction, unknown start.
# `python -m eval experiment=lab4_report`
defaults:
  - override /estimator: pf
  - override /motion: seed
  - override /measurement: seed
  - override /resampler: multinomial
  - override /extractor: max_weight
  - override /start: unknown

particles: 1000
resample_threshold: null
