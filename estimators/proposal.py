"""A linearised optimal proposal: particles drawn towards the measurement, weighted exactly.

Recommended import: ``from estimators.proposal import LinearisedProposal``.

The bootstrap PF draws ``x_t ~ p(x_t | x_{t-1})`` and weights by ``p(z | x_t)``. When the
likelihood is much narrower than the motion noise in some direction (the lidar-frame model pins
the heading to 0.02 m / range, the compass leaves it 0.024 rad wide) most draws land where the
likelihood is negligible, the ESS collapses and the estimate is noisier than the EKF's on the
same models. The optimal proposal ``p(x_t | x_{t-1}, z_t)`` avoids that; its Gaussian
approximation by local linearisation (Doucet, Godsill and Andrieu, "On sequential Monte
Carlo sampling methods for Bayesian filtering", Statistics and Computing 10, 2000, sec.
II.D.2) is one EKF update per particle:

    f = mean(x_{t-1}),   r(x) = residual(observed(z, x), predict(x)),   J = dr/dx at f
    S = J Q J^T + R,     K = Q J^T S^-1,     mu = f - K r(f),     P = (I - K J) Q

with ``Q`` the motion model's ``noise_cov`` and ``R`` the measurement's (block-diagonal over
the step's rows). ``x_t ~ N(mu, P)`` and the weight is corrected exactly,

    log w += log p(z | x_t) + log N(x_t; f, Q) - log N(x_t; mu, P)

so the filter targets the same posterior as the bootstrap PF (the linearisation only shapes
the proposal). ``J`` is a forward finite difference (step ``fd_step``) of the model's own
residual, vectorised over particles, so any measurement model with ``observed``, ``predict``,
``residual`` and ``noise_cov`` works. The transition density is the Gaussian ``N(f, Q)``:
this is exact for motion models with additive Gaussian noise whose covariance does not depend
on the state (``SpeedStateMotion``), and the proposal is skipped (a bootstrap step) on steps
whose ``Q`` is not positive definite (``dt = 0``) or without a measurement. A particle whose
``P`` is not positive definite or whose correction is not finite (a numerical failure) is
drawn from ``N(f, Q)`` instead, with correction 0 (a valid proposal for that particle).

The compiled engine computes the same (:mod:`estimators.compiled.proposal`) for models whose
kernels offer the pieces (the speed-state motion with the pylon models).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from estimators.base import FloatArray
from models.angles import wrap
from models.base import MeasurementModel, MotionModel
from models.errors import EstimationError


def _residuals(measurement: MeasurementModel, rows: FloatArray, states: FloatArray) -> FloatArray:
    """``(N, K m)``: every row's residual ``observed - predict`` at the states."""
    parts = [
        measurement.residual(measurement.observed(row, states), measurement.predict(states, row))
        for row in rows
    ]
    return np.concatenate(parts, axis=1)


def _gauss_logpdf(resid: FloatArray, chol: FloatArray) -> FloatArray:
    """``log N(resid; 0, L L^T)`` for ``(N, d)`` residuals and ``(N, d, d)`` or ``(d, d)`` L."""
    d = resid.shape[1]
    if chol.ndim == 2:
        sol = np.linalg.solve(chol, resid.T).T
        log_det = 2.0 * float(np.sum(np.log(np.diag(chol))))
    else:
        sol = np.linalg.solve(chol, resid[..., None])[..., 0]
        log_det = 2.0 * np.sum(np.log(np.diagonal(chol, axis1=1, axis2=2)), axis=1)
    return np.asarray(-0.5 * (np.sum(sol * sol, axis=1) + log_det + d * math.log(2 * math.pi)))


@dataclass(frozen=True, kw_only=True)
class LinearisedProposal:
    """The linearised optimal proposal (see the module docstring).

    Parameters
    ----------
    fd_step : float
        Finite-difference step of the measurement Jacobian (state units), > 0.
    """

    fd_step: float = 1e-6

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fd_step) and self.fd_step > 0):
            raise EstimationError(f"proposal.fd_step must be > 0, got {self.fd_step}")

    def propose(
        self,
        particles: FloatArray,
        control: FloatArray,
        dt: float,
        rows: FloatArray,
        motion: MotionModel,
        measurement: MeasurementModel,
        rng: np.random.Generator,
    ) -> tuple[FloatArray, FloatArray] | None:
        """``(new particles, log q-correction)``, or ``None`` to take a bootstrap step.

        The correction is ``log N(x; f, Q) - log N(x; mu, P)``; the PF adds it to the
        measurement's log-likelihood at the new particles.
        """
        z = np.atleast_2d(np.asarray(rows, dtype=np.float64))
        prev = np.asarray(particles, dtype=np.float64)
        if z.shape[0] == 0 or prev.shape[0] == 0:
            return None
        q = np.asarray(motion.noise_cov(prev[0], control, dt), dtype=np.float64)
        try:
            q_chol = np.asarray(np.linalg.cholesky(q), dtype=np.float64)
        except np.linalg.LinAlgError:
            return None
        space = motion.state_space
        n, d = prev.shape
        f = motion.mean(prev, control, dt)
        r0 = _residuals(measurement, z, f)  # (N, M)
        jac = np.empty((n, r0.shape[1], d))
        for k in range(d):
            shifted = f.copy()
            shifted[:, k] += self.fd_step
            jac[:, :, k] = (_residuals(measurement, z, shifted) - r0) / self.fd_step
        blocks = [np.asarray(measurement.noise_cov(row), dtype=np.float64) for row in z]
        r_cov = np.zeros((r0.shape[1], r0.shape[1]))
        i = 0
        for b in blocks:
            m = b.shape[0]
            r_cov[i : i + m, i : i + m] = b
            i += m
        jq = jac @ q  # (N, M, d)
        s = jq @ np.transpose(jac, (0, 2, 1)) + r_cov  # (N, M, M)
        gain = np.transpose(np.linalg.solve(s, jq), (0, 2, 1))  # K = Q J^T S^-1: (N, d, M)
        mu = f - np.einsum("nij,nj->ni", gain, r0)
        cov = q - gain @ jq  # (I - K J) Q
        cov = 0.5 * (cov + np.transpose(cov, (0, 2, 1))) + 1e-12 * np.eye(d)
        ok = np.ones(n, dtype=bool)
        try:
            chol = np.asarray(np.linalg.cholesky(cov), dtype=np.float64)
        except np.linalg.LinAlgError:
            chol = np.empty_like(cov)
            for i in range(n):
                try:
                    chol[i] = np.linalg.cholesky(cov[i])
                except np.linalg.LinAlgError:
                    ok[i] = False
                    chol[i] = np.eye(d)
        eps = rng.standard_normal((n, d))
        x = mu + np.einsum("nij,nj->ni", chol, eps)
        for a in space.angle_indices:
            x[:, a] = wrap(x[:, a])
        log_prior = _gauss_logpdf(space.residual(x, f), q_chol)
        with np.errstate(invalid="ignore", over="ignore"):
            correction = log_prior - _gauss_logpdf(space.residual(x, mu), chol)
        ok &= np.isfinite(correction)
        if not ok.all():
            # These particles take N(f, Q) instead, with correction 0.
            bad = ~ok
            x[bad] = f[bad] + eps[bad] @ q_chol.T
            for a in space.angle_indices:
                x[bad, a] = wrap(x[bad, a])
            correction[bad] = 0.0
        return x, correction
