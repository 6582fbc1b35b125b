"""The one exception base of the project.

Every error that a user can cause (a bad file, a bad config, a bad submission) is an
:class:`EstimationError` or a subclass. The CLI prints its message on one line and exits
with :attr:`EstimationError.exit_code` (2 for bad input), never with a traceback.
"""

from __future__ import annotations


class EstimationError(Exception):
    """Base class for user-facing errors; ``exit_code`` is what the CLI exits with."""

    exit_code: int = 2


class ModelError(EstimationError):
    """A model was built with invalid parameters (negative sigma, wrong shape, ...)."""
