"""Estimators built on :mod:`models`; they know nothing of files, Hydra or the CLI.

Recommended imports::

    from estimators.base import Estimator, Prior, StepOutput
    from estimators.particle_filter import ParticleFilter
    from estimators.ekf import EKF
    from estimators.ukf import UKF
    from estimators import resampling, extraction, weights
    from estimators.run import run_filter, FilterResult
"""

from estimators.base import Estimator, Prior, Snapshot, StepOutput
from estimators.ekf import EKF
from estimators.particle_filter import ParticleFilter
from estimators.run import FilterResult, run_filter
from estimators.ukf import UKF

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
