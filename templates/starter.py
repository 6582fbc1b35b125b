"""Starter submission for the particle-filter lab: the report's plain PF. Improve it!

Grade it locally on the public tests::

    python -m eval.grade submission=templates/starter.py

The grader imports this file and calls ``make_estimator(context)`` once per test; the object
returned must have ``reset(prior, rng)`` and ``step(dt, control, measurement)`` returning a
``StepOutput`` (see ``estimators/base.py`` and the tutorial's "Write your own filter and grade
it"). ``context``
(``eval/grading/context.py``) gives the particle budget, the map (``landmarks``,
``expected_path``), ``dt``, ``n_steps``, ``mean_speed`` (eq. 2), the start kind and, for a
known start only, ``start_pose``. It never contains ground truth.

Ideas: a better state extractor than the single heaviest particle, a resampler with less
variance, resampling only when the effective sample size drops, a measurement noise that
matches the sensor, a speed model closer to how the robot drives.
"""

from __future__ import annotations

from estimators.base import Estimator
from estimators.extraction import max_weight
from estimators.particle_filter import ParticleFilter
from estimators.resampling import multinomial
from eval.grading.context import SubmissionContext
from models.measurement import SeedPylonMeasurement
from models.motion import SeedMotion


def make_estimator(context: SubmissionContext) -> Estimator:
    """The report's Algorithm 1: eq. (1)-(2) motion, eq. (3)-(4) measurement."""
    motion = SeedMotion(mean_speed=context.mean_speed, sigma_yaw=0.024)
    landmark = (float(context.landmarks[0, 0]), float(context.landmarks[0, 1]))
    measurement = SeedPylonMeasurement(landmark=landmark, sigma=0.1)
    return ParticleFilter(
        motion=motion,
        measurement=measurement,
        num_particles=context.particles,
        resampler=multinomial,
        extractor=max_weight,
    )
