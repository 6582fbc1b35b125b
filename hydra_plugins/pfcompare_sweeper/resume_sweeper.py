"""``hydra/sweeper=resume``: Hydra's basic sweeper that drops finished runs before launching.

Hydra finds sweeper plugins only in the ``hydra_plugins`` namespace package and imports every
module there at start-up, so this module stays small; the work is in :mod:`eval.sweeper`.
"""

from __future__ import annotations

from typing import Any

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper


class ResumeSweeper(BasicSweeper):
    """The basic sweeper's combinations (same syntax, same order), minus the finished ones.

    ``runs_per_job``: how many runs one launched job executes in one process (1: one job per
    run, as the basic sweeper; more: :mod:`eval.batch`).
    """

    def __init__(
        self,
        max_batch_size: int | None = None,
        params: dict[str, str] | None = None,
        runs_per_job: int = 1,
    ) -> None:
        super().__init__(max_batch_size=max_batch_size, params=params)
        if not isinstance(runs_per_job, int) or isinstance(runs_per_job, bool) or runs_per_job < 1:
            raise ValueError(
                f"hydra.sweeper.runs_per_job must be an integer >= 1, got {runs_per_job!r}"
            )
        self.runs_per_job = runs_per_job

    def sweep(self, arguments: list[str]) -> Any:
        from eval.sweeper import run_sweep

        return run_sweep(self, arguments)
