"""Shared by the faulty samples: the reference, with a hook called before each step."""

from templates.reference import make_estimator as _reference


class Wrapped:
    def __init__(self, inner, hook):
        self.inner = inner
        self.hook = hook
        self.k = 0

    @property
    def state_space(self):
        return self.inner.state_space

    def reset(self, prior, rng):
        self.inner.reset(prior, rng)

    def step(self, dt, control, measurement):
        out = self.inner.step(dt, control, measurement)
        out = self.hook(self.k, out, control, measurement)
        self.k += 1
        return out

    def snapshot(self):
        return self.inner.snapshot()


def reference(context):
    return _reference(context)
