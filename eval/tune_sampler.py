"""Optuna's TPE sampler with a given first trial, for ``python -m eval.tune``.

Recommended use: through the sweeper's sampler option ``hydra/sweeper/sampler=
tpe_defaults_first`` with ``hydra.sweeper.sampler.first={key: value, ...}`` (the tuner writes
both). Trial 0 takes the values of ``first`` (the shipped defaults), every later trial is TPE's:
the search starts from the configuration it must beat, so TPE's model of the good region
includes the defaults from the start, and the best trial is never worse than the defaults on the
search's own seeds.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import optuna


class DefaultsFirstTPE(optuna.samplers.TPESampler):
    """:class:`optuna.samplers.TPESampler` whose trial 0 takes the values of ``first``."""

    def __init__(self, first: Mapping[str, Any] | None = None, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.first = dict(first or {})

    def sample_independent(self, study, trial, param_name, param_distribution):
        if trial.number == 0 and param_name in self.first:
            value = self.first[param_name]
            if param_distribution._contains(param_distribution.to_internal_repr(value)):
                return value
        return super().sample_independent(study, trial, param_name, param_distribution)


def defaults_first_tpe(first: Mapping[str, Any] | None = None, **kwargs: Any) -> DefaultsFirstTPE:
    """The sampler the ``tpe_defaults_first`` option instantiates (``kwargs``: TPE's)."""
    return DefaultsFirstTPE(first, **kwargs)
