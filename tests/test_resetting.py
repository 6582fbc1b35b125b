"""Measurement-driven initialisation and sensor resetting: particles drawn from the measurement
at an unknown start and when the cloud is inconsistent with the data, never on a good cloud."""

from __future__ import annotations

import numpy as np
import pytest

from estimators.base import Prior
from estimators.particle_filter import ParticleFilter
from estimators.resetting import Resetting
from eval import metrics
from eval.robustness import run_metrics
from models.errors import EstimationError
from models.measurement import LidarFrameMeasurement
from models.motion import SpeedStateMotion

LANDMARK = (0.0, 5.0)


class _NoInverse:
    """A measurement model without ``invert``."""

    dim = 2
    angle_indices = ()

    def log_likelihood(self, rows: np.ndarray, states: np.ndarray) -> np.ndarray:
        return np.zeros(len(states))


def _filter(resetting: Resetting, n: int = 500) -> ParticleFilter:
    motion = SpeedStateMotion(sigma_speed=0.1, sigma_pos=0.01)
    meas = LidarFrameMeasurement(landmark=LANDMARK, sigma=0.02, state_space=motion.state_space)
    return ParticleFilter(
        motion=motion, measurement=meas, num_particles=n, compiled=False, resetting=resetting
    )


TRUTH = np.array([[1.0, -1.0, 0.2, 0.0]])
BOX = (-5.0, 5.0, -5.0, 5.0)


def _reading(pf: ParticleFilter, rng: np.random.Generator) -> np.ndarray:
    return pf.measurement.predict(TRUTH, None) + 0.02 * rng.standard_normal((1, 2))


@pytest.mark.parametrize("seed", range(4))
def test_unknown_start_draws_the_cloud_from_the_first_reading(seed: int) -> None:
    """Without it, one 2 cm reading of a cloud over a 10 m box leaves one particle (ESS 1) and a
    covariance that excludes the truth; with it, hundreds of particles share the weight and
    the truth is inside the cloud's 99.9 % ellipse (position NEES < 13.8). One reading of one
    landmark leaves the arc of the compass's yaw error open (0.024 rad at 6 m: 15 cm), so the
    error itself stays at that size until the robot moves."""
    for frac in (0.0, 1.0):
        pf = _filter(Resetting(init_fraction=frac))
        rng = np.random.default_rng(seed)
        pf.reset(Prior(kind="unknown", pose=np.array([0, 0, 0.2]), box=BOX, yaw_std=0.0), rng)
        out = pf.step(0.1, np.array([0.2, 0, 0]), _reading(pf, rng))
        assert not out.recovered  # the initialisation is not a recovery
        assert out.cov is not None
        e = out.mean[:2] - TRUTH[0, :2]
        nees = float(e @ np.linalg.solve(out.cov[:2, :2] + 1e-12 * np.eye(2), e))
        if frac:
            assert out.ess > 100 and nees < 13.8 and np.hypot(*e) < 0.3
        else:
            assert out.ess < 5 and nees > 1000


def test_known_start_is_not_reinitialised() -> None:
    pf = _filter(Resetting(init_fraction=1.0))
    rng = np.random.default_rng(1)
    pf.reset(Prior(kind="known", pose=TRUTH[0, :3]), rng)
    out = pf.step(0.1, np.array([0.2, 0, 0]), _reading(pf, rng))
    assert np.hypot(*(out.mean[:2] - TRUTH[0, :2])) < 0.01


def test_partial_initialisation_replaces_that_fraction() -> None:
    r = Resetting(init_fraction=0.25)
    r.start(unknown_start=True)
    pf = _filter(r, n=400)
    rng = np.random.default_rng(2)
    p = np.tile([[9.0, 9.0, 0.2, 0.0]], (400, 1))
    ll = pf.measurement.log_likelihood(_reading(pf, rng), p)
    out, _, action = r.before_update(
        p, np.full(400, -np.log(400)), ll, _reading(pf, rng), pf.measurement, pf.state_space, rng
    )
    assert action == "init"
    assert int(np.sum(out[:, 0] != 9.0)) == 100
    # Only once: the next call does nothing (no reset configured).
    _, _, again = r.before_update(
        out, np.full(400, -np.log(400)), ll, _reading(pf, rng), pf.measurement, pf.state_space, rng
    )
    assert again is None


@pytest.mark.parametrize("offset", [0.0, 1.0])
def test_reset_fires_only_on_an_inconsistent_cloud(offset: float) -> None:
    """A cloud at the truth (2 cm spread) never resets in 50 readings; the same cloud 1 m off
    resets at the first reading, and afterwards the estimate is back within 10 cm."""
    pf = _filter(Resetting(reset=True, reset_fraction=0.1, threshold=20.0))
    rng = np.random.default_rng(3)
    pf.reset(Prior(kind="known", pose=TRUTH[0, :3]), rng)
    pf.set_belief(
        TRUTH + np.array([offset, 0, 0, 0]) + 0.02 * rng.standard_normal((500, 4)) * [1, 1, 0, 0],
        np.zeros(500),
    )
    flags = []
    for _ in range(50):
        out = pf.step(0.0, np.array([0.2, 0, 0]), _reading(pf, rng))
        flags.append(out.recovered)
    if offset == 0.0:
        assert not any(flags)
    else:
        assert flags[0]
        assert np.hypot(*(out.mean[:2] - TRUTH[0, :2])) < 0.1


def test_resetting_needs_an_invertible_model() -> None:
    with pytest.raises(EstimationError, match="invert"):
        ParticleFilter(
            motion=SpeedStateMotion(),
            measurement=_NoInverse(),  # type: ignore[arg-type]
            num_particles=10,
            compiled=False,
            resetting=Resetting(reset=True),
        )


def test_invalid_settings_are_rejected() -> None:
    with pytest.raises(EstimationError, match="init_fraction"):
        Resetting(init_fraction=1.5)
    with pytest.raises(EstimationError, match="threshold"):
        Resetting(threshold=0.0)
    with pytest.raises(EstimationError, match="probe"):
        Resetting(probe=0)


def test_speed_lidar_preset_recovers_a_kidnapped_robot() -> None:
    """Kidnapped by 3 m at step 600 of a simulated run: the preset's PF (resetting on) is back
    under 0.2 m within 10 steps (1 s) on 3 seeds; its ATE over the steps before the kidnap is
    that of a normal run (under 0.15 m)."""
    for seed in range(3):
        m = run_metrics(
            [
                "experiment=speed_lidar",
                "estimator=pf",
                "dataset=sim",
                "dataset.kidnap_step=600",
                "dataset.kidnap_offset=[3.0,0.0]",
                f"seed={seed}",
            ],
            keep_steps=True,
        )
        err = m["_steps"]["ate_error"].to_numpy()
        assert metrics.rmse(err[:600]) < 0.15
        assert np.all(err[610:700] < 0.2)
        assert m["recoveries"] >= 1
