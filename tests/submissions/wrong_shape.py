"""Returns only (x, y): a 2-vector, not a state."""

import numpy as np

from estimators.base import StepOutput


class XYOnly:
    def reset(self, prior, rng):
        self.pose = np.array(prior.pose[:2])

    def step(self, dt, control, measurement):
        return StepOutput(mean=self.pose.copy())


def make_estimator(context):
    return XYOnly()
