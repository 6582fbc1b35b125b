"""The starter, plus noise from numpy's legacy global generator (``np.random.normal``), which
the harness seeds from the test's seed: two runs of the same test agree."""

from dataclasses import replace

import numpy as np

from templates.starter import make_estimator as starter


class Noisy:
    def __init__(self, inner):
        self.inner = inner
        self.noise = np.random  # the legacy global state

    def reset(self, prior, rng):
        self.inner.reset(prior, rng)

    def step(self, dt, control, measurement):
        out = self.inner.step(dt, control, measurement)
        return replace(out, mean=out.mean + self.noise.normal(0.0, 0.01, out.mean.shape))


def make_estimator(context):
    return Noisy(starter(context))
