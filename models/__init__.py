"""The pure core: frames, state spaces, motion and measurement models.

Nothing here reads files or configs. Recommended imports::

    from models import frames
    from models.base import MotionModel, MeasurementModel, StateSpace
    from models.motion import SeedMotion
    from models.measurement import SeedPylonMeasurement
"""

from models.base import (
    POSE_SPACE,
    GaussianMeasurementModel,
    MeasurementModel,
    MotionModel,
    StateSpace,
)
from models.errors import EstimationError, ModelError
from models.measurement import SeedPylonMeasurement
from models.motion import SeedMotion, seed_mean_speed

__all__ = [
    "POSE_SPACE",
    "EstimationError",
    "GaussianMeasurementModel",
    "MeasurementModel",
    "ModelError",
    "MotionModel",
    "SeedMotion",
    "SeedPylonMeasurement",
    "StateSpace",
    "seed_mean_speed",
]
