"""Loops forever at step 5."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _wrap import Wrapped, reference


def hook(k, out, control, measurement):
    while k == 5:
        k = 5
    return out


def make_estimator(context):
    return Wrapped(reference(context), hook)
