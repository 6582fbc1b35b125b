"""Calls sys.exit(3) at step 10."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _wrap import Wrapped, reference


def hook(k, out, control, measurement):
    if k == 10:
        sys.exit(3)
    return out


def make_estimator(context):
    return Wrapped(reference(context), hook)
