# Hydra's basic sweeper (same override syntax) that drops finished runs before launching any
# job, records failed runs and goes on (eval/sweeper.py). See docs/how-to/sweeps.md.
_target_: hydra_plugins.pfcompare_sweeper.resume_sweeper.ResumeSweeper
max_batch_size: null   # launch the combinations in batches of this many (null: all at once)
params: null
runs_per_job: 1        # runs per launched job (one process each); >1 batches short runs
