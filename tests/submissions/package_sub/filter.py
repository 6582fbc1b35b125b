"""The package's filter: the reference solution."""

from templates.reference import make_estimator

__all__ = ["make_estimator"]
