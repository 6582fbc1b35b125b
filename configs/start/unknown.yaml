# Unknown start: uniform over the expected path's bounding box plus a margin,
# yaw from the first compass reading.
_target_: eval.builtin.start
kind: unknown
margin: 1.0    # m
yaw_std: 0.0   # rad, spread added to the first compass reading
