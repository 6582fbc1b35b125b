"""Raises at step 37."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _wrap import Wrapped, reference


def hook(k, out, control, measurement):
    if k == 37:
        raise ValueError("index out of range in my resampler")
    return out


def make_estimator(context):
    return Wrapped(reference(context), hook)
