# SLURM through hydra-submitit-launcher: `python -m eval -m hydra/launcher=slurm ...`.
# One array job per sweep, one task per run (a run needs one core and well under 1 GB).
# Set your cluster's partition/account on the command line, e.g.
#   hydra.launcher.partition=short hydra.launcher.account=mylab
# Every key of the plugin's `submitit_slurm` config is available (see docs/how-to/sweeps.md).
defaults:
  - submitit_slurm

timeout_min: 30          # per run; a 1000-particle run on the default dataset takes ~2 s
cpus_per_task: 1
mem_gb: 2
array_parallelism: 64    # at most this many runs at once
