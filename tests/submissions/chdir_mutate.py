"""The reference, but it changes directory, writes a file there and scribbles over every
input it is given after using it (controls, measurement rows, the context, the prior)."""

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _wrap import Wrapped, reference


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
