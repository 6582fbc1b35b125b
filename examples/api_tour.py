# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # pfcompare from Python
#
# One call, `api.run`, runs a configuration in memory and returns its metrics, the per-step
# table, the belief snapshots and the config; it takes the command line's overrides or a config
# dict, and gives the numbers `python -m eval` gives for the same config. Open this file as a
# notebook with jupytext (`jupytext --to notebook api_tour.py`) or run it as a script from
# this folder: `python api_tour.py`.

# %%
import os

from eval import api

PARTICLES = int(os.environ.get("API_TOUR_PARTICLES", "500"))

# %% [markdown]
# ## The main command, from Python
# `python -m eval estimator=pf particles=500` without the files:

# %%
pf = api.run(["estimator=pf", f"particles={PARTICLES}"])
print(f"PF   path RMSE {pf.path_rmse:.3f} m, ATE RMSE {pf.ate_rmse:.3f} m")
print(pf.steps[["t", "x", "y", "yaw", "path_error", "ess"]].head())

# %% [markdown]
# ## A config as a dict
# `api.config` composes the same config tree with the same checks; edit it and run it.

# %%
cfg = api.config(["estimator=ukf", "start=known"])
cfg["estimator"]["alpha"] = 0.5
ukf = api.run(cfg)
print(f"UKF  path RMSE {ukf.path_rmse:.3f} m (alpha {ukf.config['estimator']['alpha']})")

# %% [markdown]
# ## Your own parts
# A motion model of your own (`my_models.py`) through `_target_`, and an estimator of your own
# (`my_filter.py`, the grading interface `make_estimator(context)`).

# %%
mine = api.run(
    [
        "motion._target_=my_models.GaussianSpeedMotion",
        "motion.sigma_speed=0.1",
        f"particles={PARTICLES}",
    ]
)
student = api.run(["estimator=submission", "estimator.path=my_filter.py"])
for name, out in (("seed PF", pf), ("Gaussian-speed PF", mine), ("my_filter", student)):
    print(f"{name:18s} path RMSE {out.path_rmse:.3f} m")

# %% [markdown]
# ## The belief
# Snapshots every `output.snapshot_every` steps: particles and weights for the PF.

# %%
first = min(pf.snapshots)
snap = pf.snapshots[first]
print(f"step {first}: {snap.particles.shape[0]} particles, weights sum {snap.weights.sum():.3f}")

# %% [markdown]
# ## Saving
# Nothing is written unless asked; `save` writes what `python -m eval` writes, so
# `python -m eval.report` can compare it with command-line runs.

# %%
if os.environ.get("API_TOUR_SAVE"):
    print(pf.save(os.environ["API_TOUR_SAVE"]))
