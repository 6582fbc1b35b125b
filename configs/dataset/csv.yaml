# Any log in the project's CSV format: `dataset=csv dataset.path=FILE`.
_target_: datasets.sources.csv
name: csv
path: ???
# Longest accepted step between two time stamps (s); null = 10 x the median step.
max_gap: null
