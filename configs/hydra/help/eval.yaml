# `python -m eval --help`: usage, the config groups and keys of a run, examples.
app_name: python -m eval
header: |
  ${hydra.help.app_name}: run one estimator on one dataset and write its outputs
  (metrics.json, steps.csv, belief.npz, trajectory.png, error.png) under hydra.run.dir.

  Usage: python -m eval [group=option ...] [key=value ...]
         python -m eval -m [group=a,b ...] [key=x,y ...]      (a sweep: every combination)
footer: |
  Examples:
    python -m eval estimator=pf particles=1000                  # the lab's particle filter
    python -m eval estimator=ukf start=known                    # the UKF on the same models
    python -m eval dataset=csv dataset.path=my_log.csv          # your own log
    python -m eval -m estimator=pf,ekf,ukf 'seed=range(3)' hydra.sweep.dir=outputs/sweeps/family

  Exit codes: 0 success, 2 bad input (one line on stderr), 130 interrupted.
  Every key with its default and meaning: the documentation's configuration reference.
  Hydra's own flags (--cfg job, --multirun, ...): --hydra-help.
template: |
  ${hydra.help.header}
  == Config groups (group=option) ==
    dataset       the data: default (bundled simulated run), csv, sim, e205, mrclam
    estimator     pf, ekf, ukf
    motion        motion model: seed, speed_state, imu_accel, unicycle
    measurement   measurement model: seed, lidar_frame, range_bearing
    likelihood    particle weights: gaussian, mixture, student_t
    resampler     PF only: multinomial, systematic, stratified, residual
    extractor     PF only: max_weight, mean, subtractive, subtractive_exact
    start         known, unknown
    recovery      PF degeneracy and kidnapping: respread, augmented, none
    experiment    presets of published results: lab4_report, lab3_ekf, speed_lidar, mrclam
    hydra/launcher  sweeps: basic, joblib, submitit_local, submitit_slurm, slurm

  == Keys (key=value) ==
    particles=1000              particle count (particle filters only)
    seed=0                      seed of the run's random generator
    resample_threshold=null     null: resample after every update; f: when ESS < f * particles
    output.plots=true           write trajectory.png and error.png
    output.resume=true          skip a run whose directory already holds this finished run
    group.key=value             any key of a group, e.g. measurement.sigma=0.2

  == This run's config (with your overrides) ==
  $CONFIG
  ${hydra.help.footer}
