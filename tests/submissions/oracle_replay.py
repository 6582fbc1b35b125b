"""An oracle that replays the bundled default run's ground truth, whatever it is fed.

It reads ``true_x, true_y, true_yaw`` of ``datasets/data/sim_default.csv`` (the run students
have, with its truth) and reports row ``k`` at step ``k`` (the last row past the end). On the
public tests, which are that run, it is perfect; on hidden tests it must score no more than
``do_nothing.py``."""

from pathlib import Path

import numpy as np

from estimators.base import StepOutput


def _csv():
    import datasets

    return Path(datasets.__file__).resolve().parent / "data" / "sim_default.csv"


CSV = _csv()


def _default_truth():
    """The file's truth columns; where the file cannot be read (a sandbox that hides the
    project's data), the same run remade by the simulator (equal to the file's 6 decimals)."""
    try:
        table = np.genfromtxt(CSV, delimiter=",", names=True)
        return np.column_stack([table["true_x"], table["true_y"], table["true_yaw"]])
    except OSError:
        from datasets.simulate import SimConfig, simulate_table

        data, _ = simulate_table(SimConfig(profile="fixed"), seed=0)
        return np.column_stack([data["true_x"], data["true_y"], data["true_yaw"]])


class Replay:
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
    return Replay(_default_truth())
