# Any log in the project's CSV format: `dataset=csv dataset.path=FILE`.
name: csv
path: ???
