# The bootstrap particle filter (report, Algorithm 1). Its particle count is the top-level
# `particles`, its parts the `resampler`, `extractor`, `motion` and `measurement` groups.
name: pf
