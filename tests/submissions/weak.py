"""A weak but working submission: 20 particles whatever the budget, a loose likelihood."""

from estimators.particle_filter import ParticleFilter
from models.measurement import SeedPylonMeasurement
from models.motion import SeedMotion


def make_estimator(context):
    lm = (float(context.landmarks[0, 0]), float(context.landmarks[0, 1]))
    return ParticleFilter(
        motion=SeedMotion(mean_speed=context.mean_speed),
        measurement=SeedPylonMeasurement(landmark=lm, sigma=0.6),
        num_particles=20,
    )
