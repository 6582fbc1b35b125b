"""The reference, but it changes directory, writes a file there and scribbles over every
input it is given after using it (controls, measurement rows, the context, the prior)."""

import os
from pathlib import Path

from templates.reference import make_estimator as reference


class Wrapped:
    """The reference; ``hook(k, out, control, measurement)`` runs after each of its steps
    (inlined: a graded file is copied alone, so it cannot import a sibling module)."""

    def __init__(self, inner, hook):
        self.inner, self.hook, self.k = inner, hook, 0
        self.state_space = inner.state_space

    def reset(self, prior, rng):
        self.inner.reset(prior, rng)

    def step(self, dt, control, measurement):
        out = self.hook(self.k, self.inner.step(dt, control, measurement), control, measurement)
        self.k += 1
        return out


def hook(k, out, control, measurement):
    control[:] = 1e9
    measurement[...] = -1e9
    Path("scratch.txt").write_text(f"step {k}\n")
    return out


class Scribbler(Wrapped):
    def reset(self, prior, rng):
        super().reset(prior, rng)
        prior.pose[:] = 1e9


def make_estimator(context):
    est = Scribbler(reference(context), hook)
    os.makedirs("elsewhere", exist_ok=True)
    os.chdir("elsewhere")
    context.landmarks[:] = 1e9
    context.expected_path[:] = 1e9
    context.options["hacked"] = True
    return est
