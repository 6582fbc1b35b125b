"""The reference, printing 100 kB to stdout and stderr at every step."""

import os
import sys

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


LINE = "debug: " + "x" * 1000 + "\n"


def hook(k, out, control, measurement):
    sys.stdout.write(LINE * 50)
    sys.stderr.write(LINE * 25)
    os.write(1, (LINE * 25).encode())  # straight to the file descriptor, past sys.stdout
    return out


def make_estimator(context):
    print(f"flooding on {context.test_name}")
    return Wrapped(reference(context), hook)
