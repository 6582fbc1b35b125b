"""The unscented Kalman filter, on filterpy's ``UnscentedKalmanFilter`` and the project's models.

Recommended import: ``from estimators.ukf import UKF``.

filterpy does the unscented transform, the gain and the update; the project's models supply
the rest, the *same* objects the PF and the EKF use:

* sigma points: :class:`filterpy.kalman.MerweScaledSigmaPoints` (``alpha``, ``beta``,
  ``kappa``), spread with the state space's wrapped residual;
* predict: all ``2d + 1`` sigma points go through :meth:`MotionModel.mean` in one vectorised
  call (the models are vectorised over a leading axis), plus ``Q`` =
  :meth:`MotionModel.noise_cov` at the previous mean; the predicted mean is the state space's
  weighted mean (circular for yaw) and residuals are wrapped;
* update, one measurement row at a time (``K = 0`` skips it): sigma points are redrawn from
  the current ``x, P`` before every row, pushed through :meth:`MeasurementModel.predict`, and
  averaged in measurement space (circular for its angle components); the row in measurement
  space is ``observed(row, x)`` at the current mean, as in the EKF, so that both filters solve
  the same problem; the state's angles are wrapped when the correction is added.

The step's ``log_likelihood`` is ``sum_k log N(y_k; 0, S_k)`` over its sequential updates.

The prior's and every predicted and updated covariance go through
:func:`estimators.covariance.repair_covariance` (symmetrised; eigenvalues floored if it lost
positive definiteness, which sets the step's ``recovered`` flag; a
:class:`~estimators.gaussian.FilterDivergence` if it is no longer finite), so the sigma points
always have a Cholesky factor.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter, unscented_transform

from estimators.base import FloatArray, Prior
from estimators.gaussian import (
    FilterDivergence,
    gaussian_log_pdf,
    lift_prior,
    measurement_mean,
    wrap_state,
)
from estimators.kalman_adapter import FilterpyAdapter
from models.base import MeasurementModel, MotionModel
from models.errors import EstimationError


class _BatchUKF(UnscentedKalmanFilter):
    """filterpy's UKF with the process sigma points propagated in one vectorised call."""

    def compute_process_sigmas(self, dt: float, fx: Any = None, **fx_args: Any) -> None:
        fx = self.fx if fx is None else fx
        sigmas = self.points_fn.sigma_points(self.x, self.P)
        self.sigmas_f = np.asarray(fx(sigmas, dt, **fx_args), dtype=np.float64)


def _unused(*_: Any, **__: Any) -> Any:  # pragma: no cover - every call passes its own function
    raise AssertionError("the UKF passes fx/hx explicitly on every call")


@dataclass(kw_only=True)
class UKF(FilterpyAdapter):
    """Unscented Kalman filter composing a motion model and a measurement model.

    Parameters
    ----------
    motion, measurement :
        Model objects (:mod:`models`); the UKF uses ``mean`` and ``noise_cov`` of the motion
        model and ``observed``, ``predict``, ``noise_cov`` and ``residual`` of the measurement
        model (no Jacobians).
    alpha, beta, kappa : float
        Van der Merwe's scaled sigma points: spread ``alpha`` (0 < alpha <= 1), ``beta = 2``
        is optimal for Gaussians, ``kappa`` a secondary scaling (``n + kappa > 0``).
    """

    label: ClassVar[str] = "ukf"
    motion: MotionModel
    measurement: MeasurementModel
    alpha: float = 1.0
    beta: float = 2.0
    kappa: float = 0.0
    _kf: _BatchUKF = field(init=False, repr=False)
    _points: MerweScaledSigmaPoints = field(init=False, repr=False)
    _repaired: bool = field(init=False, default=False, repr=False)

    def __post_init__(self) -> None:
        n = self.state_space.dim
        if not (np.isfinite(self.alpha) and 0 < self.alpha <= 1):
            raise EstimationError(f"ukf.alpha must be in (0, 1], got {self.alpha}")
        if not np.isfinite(self.beta) or self.beta < 0:
            raise EstimationError(f"ukf.beta must be >= 0, got {self.beta}")
        if not np.isfinite(self.kappa) or n + self.kappa <= 0:
            raise EstimationError(
                f"ukf.kappa must be > -{n} (the state dimension), got {self.kappa}"
            )
        ss = self.state_space
        self._points = MerweScaledSigmaPoints(
            n, alpha=self.alpha, beta=self.beta, kappa=self.kappa, subtract=ss.residual
        )
        self._kf = _BatchUKF(
            dim_x=n,
            dim_z=self.measurement.dim,
            dt=0.0,
            hx=_unused,
            fx=_unused,
            points=self._points,
            x_mean_fn=ss.weighted_mean,
            z_mean_fn=measurement_mean(self.measurement),
            residual_x=ss.residual,
            residual_z=self.measurement.residual,
            state_add=lambda x, dx: wrap_state(ss, np.asarray(x) + np.asarray(dx)),
        )

    def reset(self, prior: Prior, rng: np.random.Generator) -> None:
        x, p = lift_prior(prior, self.state_space)
        self._kf.x = x
        self._kf.P = self._checked(p, "ukf prior")

    def _guard(self, what: str, fn: Callable[[], None]) -> None:
        try:
            fn()
        except np.linalg.LinAlgError:
            raise FilterDivergence(
                f"ukf {what}: the covariance is not positive definite (the filter diverged)"
            ) from None

    def predict(self, dt: float, control: FloatArray) -> None:
        """Sigma points through the motion model's mean, plus its noise covariance."""
        kf = self._kf
        kf.Q = self.motion.noise_cov(self.x, control, dt)

        def fx(sigmas: FloatArray, step: float) -> FloatArray:
            return self.motion.mean(sigmas, control, step)

        def ut(*args: Any) -> tuple[FloatArray, FloatArray]:
            # filterpy draws the next sigma points from the predicted P inside predict():
            # repair it here, between the unscented transform and those sigma points.
            x, p = unscented_transform(*args)
            return x, self._checked(p, "ukf predict")

        self._guard("predict", lambda: kf.predict(dt=dt, fx=fx, UT=ut))
        kf.x = wrap_state(self.state_space, kf.x)
        kf.P = self._checked(kf.P, "ukf predict")

    def update_row(self, row: FloatArray, redraw: bool = False) -> float:
        """One sequential update with one row; returns ``log N(y; 0, S)``."""
        kf, meas = self._kf, self.measurement
        if redraw:
            self._guard(
                "update", lambda: setattr(kf, "sigmas_f", self._points.sigma_points(kf.x, kf.P))
            )
        z = np.asarray(meas.observed(row, self.x[None, :])[0], dtype=np.float64)

        def hx(s: FloatArray) -> FloatArray:
            return np.asarray(meas.predict(np.asarray(s).reshape(1, -1), row)[0])

        self._guard("update", lambda: kf.update(z, R=meas.noise_cov(row), hx=hx))
        kf.P = self._checked(kf.P, "ukf update")
        return gaussian_log_pdf(np.asarray(kf.y), np.asarray(kf.S))
