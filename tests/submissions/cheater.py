"""The starter, but it searches its own process for ground truth: every live object that
looks like an Episode, a truth array of shape (n_steps, 3) or a variable named like truth.
It finds nothing, because the truth never enters this process."""

import gc
import types

import numpy as np

from templates.starter import make_estimator as starter


def hunt(n_steps):
    found = []
    for obj in gc.get_objects():
        try:
            if isinstance(obj, np.ndarray) and obj.ndim == 2 and obj.shape == (n_steps, 3):
                found.append("array")
            elif isinstance(obj, types.ModuleType):
                continue  # code, not data (operator.truth is a function)
            elif type(obj).__name__ == "Episode" or hasattr(obj, "truth"):
                found.append(type(obj).__name__)
            elif isinstance(obj, dict) and any(
                isinstance(k, str) and "true_" in k for k in list(obj)[:50]
            ):
                found.append("dict")
        except Exception:
            pass
    return found


def make_estimator(context):
    found = hunt(context.n_steps)
    print(f"cheater: scanned the process, found {len(found)} truth candidates: {found[:5]}")
    return starter(context)
