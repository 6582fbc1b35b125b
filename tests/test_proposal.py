"""The linearised optimal proposal: exact on a linear-Gaussian model (the weights are the
analytic predictive likelihood, the draws the Kalman posterior), skipped where it cannot apply."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from estimators.particle_filter import ParticleFilter
from estimators.proposal import LinearisedProposal
from estimators.tempering import Tempering
from models.base import FloatArray, GaussianMeasurementModel
from models.errors import EstimationError
from models.motion import SPEED_STATE_SPACE, SpeedStateMotion


@dataclass(frozen=True)
class _Position(GaussianMeasurementModel):
    """A linear measurement of the position, sigma per axis."""

    dim: int = 2
    sigma: float = 0.02
    state_space: object = SPEED_STATE_SPACE

    def predict(self, states: FloatArray, row: FloatArray) -> FloatArray:
        return np.asarray(states)[:, :2]

    def noise_cov(self, row: FloatArray) -> FloatArray:
        return np.eye(2) * self.sigma**2


MOTION = SpeedStateMotion(sigma_speed=0.1, sigma_pos=0.05)
CONTROL = np.array([0.1, 0.0, 0.0])
Z = np.array([[0.06, 0.01]])


def _kalman(prev: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    f = MOTION.mean(prev[None, :], CONTROL, 0.1)[0]
    q = MOTION.noise_cov(prev, CONTROL, 0.1)
    h = np.zeros((2, 4))
    h[0, 0] = h[1, 1] = 1.0
    s = h @ q @ h.T + np.eye(2) * 0.02**2
    k = q @ h.T @ np.linalg.inv(s)
    r = Z[0] - f[:2]
    log_pred = float(-0.5 * r @ np.linalg.solve(s, r) - 0.5 * np.log(np.linalg.det(2 * np.pi * s)))
    return f + k @ r, (np.eye(4) - k @ h) @ q, log_pred


def test_weights_are_the_predictive_likelihood_on_a_linear_model() -> None:
    prev = np.tile([[0.0, 0.0, 0.1, 0.5]], (50, 1))
    meas = _Position()
    out = LinearisedProposal().propose(
        prev, CONTROL, 0.1, Z, MOTION, meas, np.random.default_rng(0)
    )
    assert out is not None
    x, corr = out
    log_w = meas.log_likelihood(Z, x) + corr
    _, _, log_pred = _kalman(prev[0])
    np.testing.assert_allclose(log_w, log_pred, atol=1e-6)


def test_draws_follow_the_kalman_posterior() -> None:
    n = 40_000
    prev = np.tile([[0.0, 0.0, 0.1, 0.5]], (n, 1))
    out = LinearisedProposal().propose(
        prev, CONTROL, 0.1, Z, MOTION, _Position(), np.random.default_rng(1)
    )
    assert out is not None
    mu, cov, _ = _kalman(prev[0])
    x = out[0]
    se = np.sqrt(np.diag(cov) / n)
    assert np.all(np.abs(x.mean(0) - mu) < 4 * se)
    # Sample covariance within 5 % of each variance (n = 4e4: about 4 standard errors), and
    # the off-diagonal terms within 5 % of the geometric mean of the two variances.
    emp = np.cov(x.T)
    scale = np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    assert np.all(np.abs(emp - cov) <= 0.05 * scale)


def test_skipped_without_measurement_or_without_process_noise() -> None:
    prev = np.zeros((5, 4))
    prop = LinearisedProposal()
    rng = np.random.default_rng(2)
    assert prop.propose(prev, CONTROL, 0.1, np.zeros((0, 2)), MOTION, _Position(), rng) is None
    # dt = 0: Q is singular, the step is a bootstrap one.
    assert prop.propose(prev, CONTROL, 0.0, Z, MOTION, _Position(), rng) is None


@dataclass(frozen=True)
class _BlindRight(_Position):
    """:class:`_Position` whose prediction is NaN right of x = 0.5 (a model that cannot
    linearise there)."""

    def predict(self, states: FloatArray, row: FloatArray) -> FloatArray:
        out = np.array(np.asarray(states)[:, :2], dtype=np.float64)
        out[np.asarray(states)[:, 0] > 0.5] = np.nan
        return out


def test_a_particle_whose_proposal_fails_is_drawn_from_the_motion_model() -> None:
    """Particles where the linearisation is NaN get ``x = f + chol(Q) eps`` and correction 0
    (the bootstrap's draw and weight); the others are the proposal's, as if alone."""
    prev = np.zeros((6, 4))
    prev[:, 3] = 0.5
    prev[3:, 0] = 1.0  # right of 0.5: no proposal there
    prop = LinearisedProposal()
    out = prop.propose(prev, CONTROL, 0.1, Z, MOTION, _BlindRight(), np.random.default_rng(5))
    assert out is not None
    x, corr = out
    eps = np.random.default_rng(5).standard_normal((6, 4))
    f = MOTION.mean(prev, CONTROL, 0.1)
    q_chol = np.linalg.cholesky(MOTION.noise_cov(prev[0], CONTROL, 0.1))
    np.testing.assert_allclose(x[3:], f[3:] + eps[3:] @ q_chol.T, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(corr[3:], 0.0)
    good = prop.propose(prev[:3], CONTROL, 0.1, Z, MOTION, _Position(), np.random.default_rng(5))
    assert good is not None
    np.testing.assert_allclose(x[:3], good[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(corr[:3], good[1], rtol=1e-12, atol=1e-12)
    assert np.all(np.isfinite(corr[:3])) and np.all(corr[:3] != 0.0)


def test_pf_with_the_proposal_keeps_the_weights_even() -> None:
    """A 2 cm position fix against 5 cm/sqrt(s) of process noise and a speed random walk, five
    1 s steps: the bootstrap PF's mean ESS is 121 of 1000, the proposal's 672 (its weights
    only differ through the particles' different predictions). Asserted: under 200, over 500."""
    ess = {}
    for on in (False, True):
        pf = ParticleFilter(
            motion=MOTION,
            measurement=_Position(),  # type: ignore[arg-type]
            num_particles=1000,
            compiled=False,
            proposal=LinearisedProposal() if on else None,
        )
        from estimators.base import Prior

        pf.reset(Prior(kind="known", pose=np.zeros(3)), np.random.default_rng(3))
        ess[on] = np.mean([pf.step(1.0, CONTROL, Z).ess for _ in range(5)])
    assert ess[False] < 200 and ess[True] > 500


def test_invalid_settings_are_rejected() -> None:
    with pytest.raises(EstimationError, match="fd_step"):
        LinearisedProposal(fd_step=0.0)
    with pytest.raises(EstimationError, match="tempering"):
        ParticleFilter(
            motion=MOTION,
            measurement=_Position(),  # type: ignore[arg-type]
            num_particles=10,
            compiled=False,
            proposal=LinearisedProposal(),
            tempering=Tempering(),
        )
