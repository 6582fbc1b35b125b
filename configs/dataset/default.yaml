# The bundled default dataset: a simulated seed-scenario run with ground truth
# (datasets/data/sim_default.csv, made by `python -m datasets.make_default`).
name: csv
path: null
