"""The pure core: frames, state spaces, motion and measurement models.

Nothing here reads files or configs. Recommended imports::

    from models import frames
    from models.base import MotionModel, MeasurementModel, StateSpace
    from models.motion import SeedMotion, SpeedStateMotion, ImuAccelMotion
    from models.measurement import SeedPylonMeasurement, LidarFrameMeasurement
"""

from models.base import (
    POSE_SPACE,
    GaussianMeasurementModel,
    MeasurementModel,
    MotionModel,
    StateSpace,
)
from models.errors import EstimationError, ModelError
from models.measurement import LidarFrameMeasurement, SeedPylonMeasurement
from models.motion import (
    IMU_STATE_SPACE,
    SPEED_STATE_SPACE,
    ImuAccelMotion,
    SeedMotion,
    SpeedStateMotion,
    seed_mean_speed,
)

__all__ = [
    "IMU_STATE_SPACE",
    "POSE_SPACE",
    "SPEED_STATE_SPACE",
    "EstimationError",
    "GaussianMeasurementModel",
    "ImuAccelMotion",
    "LidarFrameMeasurement",
    "MeasurementModel",
    "ModelError",
    "MotionModel",
    "SeedMotion",
    "SeedPylonMeasurement",
    "SpeedStateMotion",
    "StateSpace",
    "seed_mean_speed",
]
