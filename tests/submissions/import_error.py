"""Fails at import: a module that does not exist."""

import numpy_but_misspelled  # noqa: F401


def make_estimator(context):  # pragma: no cover - never reached
    raise AssertionError
