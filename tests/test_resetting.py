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


def _drift_actions(resetting: Resetting, seed: int, offset: float) -> list[str | None]:
    """``before_update`` on a fixed cloud (500 particles, 1 cm around TRUTH, its yaw known to
    0.003 rad) fed fresh readings of TRUTH: 100 with the cloud at TRUTH, then 40 with it moved
    ``offset`` m along the line of sight: what it did at each reading. Along the line of sight
    the lidar's range pins the position (the compass cannot explain the offset away), so 8 cm
    (4 lidar sigmas) costs the cloud a few nats at every reading."""
    pf = _filter(resetting)
    rng = np.random.default_rng(seed)
    resetting.start(unknown_start=False)
    sight = np.subtract(LANDMARK, TRUTH[0, :2])
    sight /= np.hypot(*sight)
    cloud = np.tile(TRUTH, (500, 1))
    cloud[:, :2] += 0.01 * rng.standard_normal((500, 2))
    cloud[:, 2] += 0.003 * rng.standard_normal(500)
    lw = np.full(500, -np.log(500))
    actions = []
    for k in range(140):
        z = _reading(pf, rng)
        moved = cloud.copy()
        moved[:, :2] += (offset if k >= 100 else 0.0) * sight
        ll = pf.measurement.log_likelihood(z, moved)
        _, _, action = resetting.before_update(
            moved, lw, ll, z, pf.measurement, pf.state_space, rng
        )
        actions.append(action)
    return actions


@pytest.mark.parametrize("seed", range(3))
def test_averaged_trigger_resets_a_cloud_that_drifted_a_few_centimetres(seed: int) -> None:
    """A cloud 8 cm off loses a few nats at every reading (4 to 19 here): under a per-step
    threshold of 40 (no reset in 40 readings), but the short-term average of the probe's
    advantage rises 3 nats above the long-term one (learnt on the 100 readings of the
    consistent cloud) within 15 readings: a reset. A cloud that stays at the truth never fires
    either trigger."""
    assert _drift_actions(Resetting(reset=True, threshold=40.0), seed, 0.08) == [None] * 140
    averaged = _drift_actions(Resetting(reset=True, threshold=40.0, average_drop=3.0), seed, 0.08)
    assert averaged[:100] == [None] * 100 and "reset" in averaged[100:115]
    consistent = Resetting(reset=True, threshold=40.0, average_drop=3.0)
    assert _drift_actions(consistent, seed, 0.0) == [None] * 140


def test_averaged_trigger_restarts_its_short_term_average_after_a_reset() -> None:
    """Hand-fed gaps (alpha_fast 0.1, alpha_slow 0.01, drop 3): 200 gaps of 2 set both
    averages to 2; each 12 then moves the short-term one by a tenth of the way (3, 3.9, 4.71)
    and the long-term one by a hundredth (2.1, 2.199, 2.29701). The fourth would make them
    5.439 and 2.39402, 3.045 apart: it fires, the long-term average keeps 2.29701 and the
    short-term one restarts there; a NaN gap changes nothing."""
    r = Resetting(reset=True, average_drop=3.0, alpha_fast=0.1, alpha_slow=0.01)
    for _ in range(200):
        assert not r._drifting(2.0)
    assert (r._fast, r._slow) == (pytest.approx(2.0), pytest.approx(2.0))
    for fast, slow in [(3.0, 2.1), (3.9, 2.199), (4.71, 2.29701)]:
        assert not r._drifting(12.0)
        assert (r._fast, r._slow) == (pytest.approx(fast), pytest.approx(slow))
    assert r._drifting(12.0)
    assert r._fast == r._slow == pytest.approx(2.29701)
    assert not r._drifting(float("nan")) and r._fast == pytest.approx(2.29701)


def test_averaged_trigger_does_not_keep_the_first_gap() -> None:
    """The long-term average is the plain mean of the first 1 / alpha_slow gaps: after a first
    gap of 30 and ten of 2 it is (30 + 20) / 11, not the 27.3 of an average that started at 30
    with weight 0.01; the short-term one is the mean of the first ten (4.8), then moved by a
    tenth towards 2 (4.52). A new run (``start``) forgets both averages."""
    r = Resetting(reset=True, average_drop=3.0, alpha_fast=0.1, alpha_slow=0.01)
    for gap in [30.0] + [2.0] * 10:
        assert not r._drifting(gap)
    assert r._slow == pytest.approx(50.0 / 11.0)
    assert r._fast == pytest.approx(4.52)
    r.start(unknown_start=False)
    assert not r._drifting(5.0) and (r._fast, r._slow) == (5.0, 5.0)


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
    with pytest.raises(EstimationError, match="average_drop"):
        Resetting(average_drop=0.0)
    with pytest.raises(EstimationError, match="alpha_slow"):
        Resetting(average_drop=3.0, alpha_fast=0.01, alpha_slow=0.1)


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
