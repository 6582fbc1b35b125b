# Main config of `python -m eval`. Every part is a config group; override with
# `group=option` (e.g. `estimator=pf start=known dataset=sim`) or a key (`particles=100`).
defaults:
  - dataset: default
  - estimator: pf
  - motion: seed
  - measurement: seed
  - resampler: multinomial
  - extractor: max_weight
  - start: unknown
  - likelihood: gaussian   # robust options: mixture, student_t (particle weights)
  - recovery: respread     # none, respread, augmented (kidnapping)
  - _self_
  # Named presets that bundle the settings of a published result (configs/experiment/):
  # `experiment=lab4_report`, `experiment=lab3_ekf`, `experiment=speed_lidar`.
  - experiment: null
  # Sweeps (-m): finished runs are dropped before any job starts, failed runs are recorded and
  # the sweep goes on (configs/hydra/sweeper/resume.yaml, docs/how-to/sweeps.md).
  - override hydra/sweeper: resume
  - override hydra/help: eval   # `python -m eval --help` (configs/hydra/help/eval.yaml)

# Number of particles (particle estimators only).
particles: 1000
# Seed of the run's numpy Generator: same config and seed, same numbers.
seed: 0
# null: resample after every measurement update (the report); a fraction f in (0, 1]:
# resample only when ESS < f * particles.
resample_threshold: null

# How runs are scored (eval/trajectory.py; docs/explanation/statistics.md).
evaluation:
  rpe_distance: 1.0    # m, window of the distance RPE (travelled along the ground truth)
  rpe_time: 1.0        # s, window of the time RPE
  align: false         # true: SE(2) Umeyama-align the estimate onto the truth before ATE/RPE/NEES
                       # (for logs whose estimate and truth frames differ; map-frame runs: false)

# Robustness techniques of the particle filter (docs/explanation/pf-robustness.md says which
# run on the compiled engine).
# All off by default: the report's filter. The presets for the better models turn some on.
pf:
  # Gaussian-kernel roughening after resampling, bandwidth = scale x the optimal
  # (4 / (N (d + 2)))^(1 / (d + 4)) of the cloud's own covariance (Musso et al. 2001).
  regularisation:
    enabled: false
    scale: 1.0
    dims: null           # state dimensions to jitter; null = all
    shrink: false        # Liu-West shrinkage towards the mean: the cloud keeps its covariance
  # Progressive correction (Oudjane & Musso 2000): an update that would drop the ESS below
  # ess_fraction x N is applied in stages, resampling and roughening between them.
  tempering:
    enabled: false
    ess_fraction: 0.5
    max_stages: 8
  # KLD-sampling (Fox 2003): the count adapts at each resampling, between min and max.
  kld:
    enabled: false
    epsilon: 0.05        # KL bound
    delta: 0.01          # probability the bound fails
    bin_size: [0.1, 0.1, 0.1]   # m, m, rad
    min_particles: 100
    max_particles: null  # null = particles
    batch: 50
  # Sensor resetting (Lenser & Veloso 2000): particles drawn from the measurement itself.
  resetting:
    init_fraction: 0.0   # unknown start: fraction drawn from the first measurement (0 = off)
    reset: false         # replace reset_fraction of the cloud when it is inconsistent with the data
    reset_fraction: 0.1
    threshold: 20.0      # nats by which measurement-drawn states must explain the data better
    probe: 100           # states drawn from the measurement for that test
    heading_std: 0.0     # rad added to the headings of states drawn at a reset
    # Averaged trigger (augmented MCL's short/long averages, of the probe's advantage): also
    # reset while its short-term average exceeds the long-term one by average_drop nats.
    average_drop: null   # nats; null = the per-step threshold only
    alpha_fast: 0.1      # smoothing factor of the short-term average
    alpha_slow: 0.01     # smoothing factor of the long-term average
  # Linearised optimal proposal (Doucet et al. 2000): each particle drawn from its own EKF
  # update towards the measurement, weighted exactly. Gaussian-noise motion models only.
  proposal:
    enabled: false
    fd_step: 1.0e-6      # finite-difference step of the measurement Jacobian

output:
  plots: true          # write trajectory.png and error.png
  diagnostics: true    # with plots: also diagnostics.png (errors ±2σ, NEES, NIS, ESS)
  tum: true            # write estimate.tum (and truth.tum) in the TUM format that evo reads
  animation: false     # true: also belief.gif, the belief over time with truth and measurements
  animation_every: 10  # steps between two frames of belief.gif
  snapshot_every: 50   # keep the belief every N steps for the trajectory plot
  progress: auto       # progress bar: auto (only on a terminal), true, false
  resume: true         # skip a run whose directory already holds a finished run of this config

hydra:
  run:
    dir: outputs/runs/${now:%Y-%m-%d_%H-%M-%S}_${oc.select:estimator.name,run}
  sweep:
    # Name the sweep (hydra.sweep.dir=outputs/sweeps/NAME) to resume it by repeating the command.
    dir: outputs/sweeps/${now:%Y-%m-%d_%H-%M-%S}
    # One directory per combination, named by its overrides (sorted; output.* left out), so a
    # repeated sweep maps every combination to the same directory: particles=10,seed=0,start=known
    subdir: ${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [output.plots, output.progress, output.resume, output.snapshot_every]
  callbacks:
    # Sweep-level progress bar and, at the end of every multirun, the report (eval/report.py).
    sweep:
      _target_: eval.sweep.SweepCallback
      report: true
