"""A submission that does nothing: it reports the prior's mean pose at every step."""

import numpy as np

from estimators.base import StepOutput


class Still:
    def reset(self, prior, rng):
        # The start pose (known start) or the centre of the start box (unknown start).
        self.pose = np.asarray(prior.pose, dtype=float)

    def step(self, dt, control, measurement):
        return StepOutput(mean=self.pose.copy(), cov=np.eye(3))


def make_estimator(context):
    return Still()
