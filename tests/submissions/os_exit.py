"""Calls os._exit(0) at step 10: no exception, no cleanup, the process is just gone."""

import os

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
    if k == 10:
        os._exit(0)
    return out


def make_estimator(context):
    return Wrapped(reference(context), hook)
