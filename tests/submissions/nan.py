"""Returns NaN estimates from step 10 on."""

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _wrap import Wrapped, reference


def hook(k, out, control, measurement):
    if k >= 10:
        return replace(out, mean=np.full_like(out.mean, np.nan))
    return out


def make_estimator(context):
    return Wrapped(reference(context), hook)
