"""Progressive correction: the stage exponents keep the ESS at the target, and a tempered PF
update of a sharp likelihood on a spread prior lands near the analytic posterior."""

from __future__ import annotations

import numpy as np
import pytest

from estimators.base import Prior
from estimators.particle_filter import ParticleFilter
from estimators.regularisation import Regularisation
from estimators.tempering import Tempering, next_exponent, tempered_ess
from models.errors import EstimationError
from models.measurement import LidarFrameMeasurement
from models.motion import SpeedStateMotion


def test_exponent_keeps_the_ess_at_the_target() -> None:
    rng = np.random.default_rng(0)
    n = 1000
    lw = np.full(n, -np.log(n))
    ll = -0.5 * (rng.standard_normal(n) * 30) ** 2  # a likelihood far sharper than the cloud
    assert tempered_ess(lw, ll, 1.0) < 50
    a = next_exponent(lw, ll, 1.0, 0.5 * n)
    assert 0 < a < 1
    assert tempered_ess(lw, ll, a) == pytest.approx(0.5 * n, rel=0.01)
    # A flat likelihood needs no stages: the whole exponent at once.
    assert next_exponent(lw, np.zeros(n), 0.7, 0.5 * n) == 0.7


def test_needed_only_when_the_ess_would_drop() -> None:
    n = 100
    lw = np.full(n, -np.log(n))
    t = Tempering(ess_fraction=0.5)
    assert not t.needed(lw, np.zeros(n))
    sharp = np.zeros(n)
    sharp[1:] = -50.0
    assert t.needed(lw, sharp)


def test_invalid_settings_are_rejected() -> None:
    with pytest.raises(EstimationError, match="ess_fraction"):
        Tempering(ess_fraction=1.0)
    with pytest.raises(EstimationError, match="max_stages"):
        Tempering(max_stages=1)


def _one_update(
    tempering: Tempering | None, seed: int, sigma: float = 0.005
) -> tuple[np.ndarray, np.ndarray, float]:
    """One lidar update (``sigma``) of a 1000-particle cloud uniform over a 2 m box, no motion."""
    motion = SpeedStateMotion(sigma_speed=0.0, sigma_yaw=0.0, sigma_pos=0.0)
    meas = LidarFrameMeasurement(landmark=(0.0, 4.0), sigma=sigma, state_space=motion.state_space)
    pf = ParticleFilter(
        motion=motion,
        measurement=meas,
        num_particles=1000,
        compiled=False,
        tempering=tempering,
        regularisation=Regularisation(),
    )
    rng = np.random.default_rng(seed)
    pf.reset(Prior(kind="unknown", pose=np.zeros(3), box=(-1.0, 1.0, -1.0, 1.0)), rng)
    truth = np.array([[0.3, 0.2, 0.0, 0.0]])
    z = meas.predict(truth, None)
    out = pf.step(0.1, np.zeros(3), z)
    return out.mean[:2] - truth[0, :2], pf.particles, out.log_likelihood


def test_tempered_update_approaches_the_posterior() -> None:
    """Without tempering the estimate is the one particle nearest to the truth (about 3 cm off
    for 1000 particles in a 2 m box); tempered, the cloud is moved to the likelihood's mode:
    over 5 seeds the mean error is below 1.5 cm and better than the untempered one."""
    plain = [np.hypot(*_one_update(None, s)[0]) for s in range(5)]
    tempered = [np.hypot(*_one_update(Tempering(ess_fraction=0.5), s)[0]) for s in range(5)]
    assert np.mean(tempered) < 0.015
    assert np.mean(tempered) < np.mean(plain)


def test_tempered_log_likelihood_estimates_the_same_quantity() -> None:
    """The stage normalisers multiply to an estimate of log p(z). Here p(z) is known: a 10 cm
    lidar and a prior uniform over a 2 m x 2 m box give p(z) = 1/4 (the Gaussian integrates to
    1 over the box). Over 20 seeds the one-stage estimate is within 0.05 nats of log(1/4);
    tempered in several stages (ess_fraction 0.9) it is biased upwards by the moves between
    stages (which are not exactly invariant): measured +0.16 nats, asserted below 0.25."""
    exact = np.log(0.25)
    plain = [_one_update(None, s, sigma=0.1)[2] for s in range(20)]
    tempered = [_one_update(Tempering(ess_fraction=0.9), s, sigma=0.1)[2] for s in range(20)]
    assert abs(np.mean(plain) - exact) < 0.05
    assert abs(np.mean(tempered) - exact) < 0.25
