"""A folder submission: the entry point lives in a helper module of the package."""

from .filter import make_estimator

__all__ = ["make_estimator"]
