# The default rubric of the particle-filter lab (python -m eval.grade ... rubric=default).
# Format: docs/how-to/grading.md, or eval/grading/rubric.py. Every metric is lower-is-better;
# credit is linear between full_credit and zero_credit. Hidden tests regenerate their data
# from the simulator at grading time (nothing hidden sits on disk but this file: a course
# keeps its real rubric out of the students' repository).
name: lab4-default
description: >
  Particle-filter localization around one pylon (the report's lab). Three public tests on the
  bundled dataset; four hidden tests on simulated runs the students never saw: another seed,
  noisier sensors, an unknown start on noisy data, and a small particle budget.
visibility: visible
import_time_limit: 60
# Gradescope's leaderboard (results.json) and the class report's leaderboard table.
leaderboard:
  - {name: Score, value: score}
  - {name: "New run ATE (m)", test: 4}
  - {name: "100 particles ATE (m)", test: 7}
defaults:
  particles: 500
  start: known
  seed: 0
  time_limit: 120      # wall-clock s for make_estimator + reset + every step
  memory_mb: 2048
  cpu_budget: 3        # CPU s after the import: 3 x the reference solution's on this machine
  visibility: visible
tests:
  - name: "public: default dataset, known start (ATE)"
    dataset: {name: csv, path: null}
    metric: ate_rmse
    full_credit: 0.12
    zero_credit: 0.35
    points: 10
    tags: [public]
  - name: "public: default dataset, known start (path error)"
    dataset: {name: csv, path: null}
    metric: path_rmse
    full_credit: 0.06
    zero_credit: 0.25
    points: 10
    tags: [public]
  - name: "public: default dataset, unknown start (ATE)"
    dataset: {name: csv, path: null}
    start: unknown
    metric: ate_rmse
    full_credit: 0.15
    zero_credit: 0.35
    points: 10
    tags: [public]
  - name: "hidden: new run (ATE)"
    dataset: {name: sim, seed: 101, n_steps: 800, layout: varied}
    seed: 1
    metric: ate_rmse
    full_credit: 0.15
    zero_credit: 0.40
    points: 17.5
    visibility: after_due_date
    tags: [hidden]
  - name: "hidden: noisy sensors (ATE)"
    dataset: {name: sim, seed: 102, n_steps: 800, layout: varied, compass_sigma: 0.05, lidar_sigma: 0.03, lidar_miss: 0.2}
    seed: 2
    metric: ate_rmse
    full_credit: 0.25
    zero_credit: 0.50
    points: 17.5
    visibility: after_due_date
    tags: [hidden, robustness]
  - name: "hidden: noisy sensors, unknown start (ATE)"
    dataset: {name: sim, seed: 103, n_steps: 800, layout: varied, compass_sigma: 0.05, lidar_sigma: 0.03, lidar_miss: 0.2}
    start: unknown
    seed: 3
    metric: ate_rmse
    full_credit: 0.25
    zero_credit: 0.50
    points: 17.5
    visibility: after_due_date
    tags: [hidden, robustness]
  - name: "hidden: small budget, 100 particles (ATE)"
    dataset: {name: sim, seed: 104, n_steps: 800, layout: varied}
    particles: 100
    seed: 4
    metric: ate_rmse
    full_credit: 0.18
    zero_credit: 0.50
    points: 17.5
    visibility: after_due_date
    tags: [hidden, budget]
