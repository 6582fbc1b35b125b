"""The PF's reported uncertainty on data drawn from its own models (a well-specified filter):
its position NEES lands inside the 95 % bounds about as often as the EKF's."""

from __future__ import annotations

import numpy as np

from estimators.base import Estimator, Prior
from estimators.ekf import EKF
from estimators.extraction import mean
from estimators.particle_filter import ParticleFilter
from estimators.proposal import LinearisedProposal
from estimators.regularisation import Regularisation
from estimators.run import run_filter
from eval import metrics
from models.measurement import LidarFrameMeasurement
from models.motion import SpeedStateMotion

STEPS, DT = 300, 0.1
MOTION = SpeedStateMotion(sigma_speed=0.1)
MEAS = LidarFrameMeasurement(landmark=(0.0, 3.0), sigma=0.02, state_space=MOTION.state_space)


def _own_data(seed: int) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """Truth, controls and readings drawn from MOTION and MEAS themselves: a compass turning at
    0.3 rad/s, the speed a random walk from rest, the lidar with its own noise."""
    rng = np.random.default_rng(seed)
    x = np.zeros((1, 4))
    truth, controls, rows = [], [], []
    for k in range(STEPS):
        c = np.array([float(np.angle(np.exp(0.03j * k))), 0.0, 0.0])
        x = MOTION.sample(x, c, DT, rng)
        truth.append(x[0].copy())
        controls.append(c)
        rows.append(MEAS.predict(x, None) + MEAS.sigma * rng.standard_normal((1, 2)))
    return np.array(truth), controls, rows


def _in_bounds(est: Estimator, seed: int) -> float:
    truth, controls, rows = _own_data(seed)
    fr = run_filter(
        est,
        t=np.arange(STEPS) * DT,
        dt=np.full(STEPS, DT),
        controls=controls,
        measurements=rows,
        prior=Prior(kind="known", pose=np.zeros(3), pose_std=(0.01, 0.01, 0.01)),
        rng=np.random.default_rng(100 + seed),
        snapshot_every=0,
    )
    nees = metrics.position_nees(fr.means[:, :3], fr.covs[:, :2, :2], truth[:, :3])
    return metrics.fraction_in_chi2_bounds(nees[np.isfinite(nees)], 2)


def _pf(scale: float | None, proposal: bool = False) -> ParticleFilter:
    return ParticleFilter(
        motion=MOTION,
        measurement=MEAS,
        num_particles=1000,
        extractor=mean,
        compiled=False,
        regularisation=None if scale is None else Regularisation(scale=scale),
        proposal=LinearisedProposal() if proposal else None,
    )


def test_pf_is_about_as_consistent_as_the_ekf() -> None:
    """Fraction of steps inside the two-sided 95 % bounds, measured over seeds 0-4 (1000
    particles, weighted-mean estimate): EKF 0.90-0.98 (mean 0.94); the PF with the linearised
    proposal and regularisation at 0.8 (the ``speed_lidar`` preset's) 0.95-0.98 (mean 0.97);
    regularised at 0.8 with the bootstrap proposal 0.84-0.97 (mean 0.91); the plain bootstrap
    PF 0.79-0.87 (mean 0.81: overconfident, its cloud collapses to copies). Asserted on seeds
    0-2: the preset's PF >= 0.90 on average and within 0.05 of the EKF's, the regularised
    bootstrap PF >= 0.85, both above the plain PF."""
    seeds = range(3)
    ekf = np.mean([_in_bounds(EKF(motion=MOTION, measurement=MEAS), s) for s in seeds])
    preset = np.mean([_in_bounds(_pf(0.8, proposal=True), s) for s in seeds])
    reg = np.mean([_in_bounds(_pf(0.8), s) for s in seeds])
    plain = np.mean([_in_bounds(_pf(None), s) for s in seeds])
    assert ekf > 0.85  # the reference filter is consistent on its own model
    assert preset >= 0.90 and preset >= ekf - 0.05
    assert reg >= 0.85
    assert plain < min(reg, preset)
