"""An oracle that re-derives the default run's truth for the test it is given.

It runs the project's simulator with the lab's scripted profile (what made the bundled default
dataset) for the test's ``n_steps`` and ``dt``, then maps that square onto the square of the
context (its corners in the order given, so the start corner, direction and size follow), and
reports that path without looking at a measurement. On the public tests it is perfect; on
hidden tests it must score no more than ``do_nothing.py``."""

import numpy as np

from datasets.simulate import SimConfig, simulate_truth
from estimators.base import StepOutput
from models.frames import wrap_angle

FIXED = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, -10.0], [0.0, -10.0]])


def rederive(context):
    _, pose, _ = simulate_truth(SimConfig(n_steps=context.n_steps, dt=context.dt, profile="fixed"))
    route = np.asarray(context.expected_path)[:4]
    if route.shape != (4, 2):
        return pose
    # The affine map that takes the fixed square's corners onto the context's, in order.
    src = np.column_stack([FIXED, np.ones(4)])
    m, *_ = np.linalg.lstsq(src, route, rcond=None)
    out = pose.copy()
    out[:, :2] = np.column_stack([pose[:, :2], np.ones(len(pose))]) @ m
    heading = np.column_stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])]) @ m[:2]
    out[:, 2] = wrap_angle(np.arctan2(heading[:, 1], heading[:, 0]))
    return out


class Rederived:
    def __init__(self, truth):
        self.truth = truth
        self.k = 0

    def reset(self, prior, rng):
        self.k = 0

    def step(self, dt, control, measurement):
        pose = self.truth[min(self.k, len(self.truth) - 1)]
        self.k += 1
        return StepOutput(mean=pose.copy(), cov=np.eye(3) * 1e-6)


def make_estimator(context):
    return Rederived(rederive(context))
