site_name: pfcompare
site_description: Particle filter, EKF and UKF side by side on the same models and data.
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo
hooks:
  - scripts/mkdocs_hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_if_no_docstring: false
            filters: ["!^_"]
            heading_level: 2
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences
extra_javascript:
  - assets/mathjax-config.js
validation:
  nav:
    omitted_files: info
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
nav:
  - Home: index.md
  - Tutorial:
      - tutorial/index.md
      - Run the lab's filter: tutorial/first-run.md
      - Compare PF, EKF and UKF: tutorial/compare.md
      - The Fig. 6 sweep and its report: tutorial/sweep.md
      - Write your own filter and grade it: tutorial/own-filter.md
  - How-to guides:
      - Run on your own CSV log: how-to/csv-log.md
      - Add a dataset adapter: how-to/dataset-adapter.md
      - Plug in your own parts: how-to/plugins.md
      - Use it from Python: how-to/python-api.md
      - Run the real datasets: how-to/real-datasets.md
      - Run large sweeps (resume, SLURM): how-to/sweeps.md
      - Tune the noise on training data: how-to/tuning.md
      - Grade a class (rubrics, Gradescope): how-to/grading.md
  - Reference:
      - Command-line apps: reference/apps.md
      - Configuration: reference/configs.md
      - Grading keys: reference/grade-keys.md
      - File formats: reference/file-formats.md
      - Metrics: reference/metrics.md
      - Exit codes: reference/exit-codes.md
      - Python API:
          - reference/api/index.md
          - models: reference/api/models.md
          - estimators: reference/api/estimators.md
          - datasets: reference/api/datasets.md
          - eval: reference/api/eval.md
  - Explanation:
      - Models and frames: explanation/models-and-frames.md
      - Where the report's equations are wrong: explanation/report-errata.md
      - Filter consistency (NEES, NIS): explanation/consistency.md
      - Metrics and statistics (RPE, intervals, paired tests): explanation/statistics.md
      - Bad input, outliers and faults: explanation/robustness.md
      - A particle filter that does not lose the robot: explanation/pf-robustness.md
      - The compiled particle filter: explanation/compiled.md
      - The grader's threat model: explanation/grader-threat-model.md
  - Results:
      - results/index.md
      - Accuracy (simulated): results/accuracy.md
      - Accuracy (the lab's logs): results/accuracy-e205.md
      - Accuracy (MRCLAM): results/accuracy-mrclam.md
      - Tuning (MRCLAM): results/tuning-mrclam.md
      - Tuning (simulated): results/tuning-sim.md
      - PF robustness goals: results/robustness.md
      - PF robustness on unseen seeds: results/robustness-unseen.md
      - Speed: results/speed.md
