"""The reference, printing 100 kB to stdout and stderr at every step."""

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _wrap import Wrapped, reference

LINE = "debug: " + "x" * 1000 + "\n"


def hook(k, out, control, measurement):
    sys.stdout.write(LINE * 50)
    sys.stderr.write(LINE * 25)
    os.write(1, (LINE * 25).encode())  # straight to the file descriptor, past sys.stdout
    return out


def make_estimator(context):
    print(f"flooding on {context.test_name}")
    return Wrapped(reference(context), hook)
