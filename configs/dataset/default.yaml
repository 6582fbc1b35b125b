# The bundled default dataset: a simulated seed-scenario run with ground truth
# (datasets/data/sim_default.csv, made by `python -m datasets.make_default`).
name: csv
path: null         # null: the bundled datasets/data/sim_default.csv
# Longest accepted step between two time stamps (s); null = 10 x the median step.
max_gap: null
