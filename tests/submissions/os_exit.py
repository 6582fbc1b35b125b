"""Calls os._exit(0) at step 10: no exception, no cleanup, the process is just gone."""

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _wrap import Wrapped, reference


def hook(k, out, control, measurement):
    if k == 10:
        os._exit(0)
    return out


def make_estimator(context):
    return Wrapped(reference(context), hook)
