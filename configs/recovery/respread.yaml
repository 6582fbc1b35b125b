# When every particle's weight vanishes (-inf/NaN), re-spread the particles: uniform_fraction of
# them uniformly over the expected path's bounding box plus margin, the rest around the current
# estimate with standard deviations `spread`; then weight them with the step's measurement.
name: respread
spread: [0.5, 0.5, 0.1]   # m, m, rad
uniform_fraction: 0.1     # fraction of particles spread uniformly over the box
margin: 1.0               # m, around the expected path and landmarks
