"""Estimators built on :mod:`models`; they know nothing of files, Hydra or the CLI.

Recommended imports::

    from estimators.base import Estimator, Prior, StepOutput
    from estimators.compiled import make_particle_filter   # compiled or numpy PF
    from estimators.particle_filter import ParticleFilter   # the numpy PF
    from estimators.ekf import EKF
    from estimators.ukf import UKF
    from estimators import resampling, extraction, weights
    from estimators.run import run_filter, FilterResult
"""

from typing import TYPE_CHECKING, Any

from estimators.base import Estimator, Prior, Snapshot, StepOutput
from estimators.particle_filter import ParticleFilter
from estimators.run import FilterResult, run_filter

if TYPE_CHECKING:
    from estimators.ekf import EKF
    from estimators.ukf import UKF


def __getattr__(name: str) -> Any:
    # EKF and UKF import filterpy, which imports scipy.stats (about 1 s): only on first use,
    # so a PF run (`python -m eval`) does not pay for them.
    if name == "EKF":
        from estimators.ekf import EKF

        return EKF
    if name == "UKF":
        from estimators.ukf import UKF

        return UKF
    raise AttributeError(f"module 'estimators' has no attribute {name!r}")


__all__ = [
    "EKF",
    "UKF",
    "Estimator",
    "FilterResult",
    "ParticleFilter",
    "Prior",
    "Snapshot",
    "StepOutput",
    "run_filter",
]
