# Optuna's TPE sampler whose first trial is the shipped defaults (`python -m eval.tune` sets
# `first`): the search starts from the configuration it has to beat and TPE's model of the good
# region includes it (eval/tune_sampler.py).
_target_: eval.tune_sampler.defaults_first_tpe
seed: null              # the sampler's seed (same seed, same trials)
n_startup_trials: 10    # random trials (after the first) before TPE models the objective
multivariate: false     # true: TPE models the parameters jointly (optuna's experimental option)
first: null             # {config key: value} of the first trial; null: every trial sampled
