"""Allocates 50 GB at step 3."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _wrap import Wrapped, reference


def hook(k, out, control, measurement):
    if k == 3:
        big = np.ones(50 * 1024**3 // 8)
        out = type(out)(mean=out.mean + big[:3])
    return out


def make_estimator(context):
    return Wrapped(reference(context), hook)
