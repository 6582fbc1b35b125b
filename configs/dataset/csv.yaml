# Any log in the project's CSV format: `dataset=csv dataset.path=FILE`.
name: csv
path: ???          # the CSV file (see the CSV format); a relative path is from where you run
# Longest accepted step between two time stamps (s); null = 10 x the median step.
max_gap: null
