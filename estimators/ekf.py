"""The extended Kalman filter, on filterpy's ``ExtendedKalmanFilter`` and the project's models.

Recommended import: ``from estimators.ekf import EKF``.

One step, with the *same* model objects the particle filter uses:

1. predict (nonlinear): ``x = f(x, u, dt)`` with :meth:`MotionModel.mean`,
   ``P = F P F^T + Q`` with ``F`` = :meth:`MotionModel.jacobian` and ``Q`` =
   :meth:`MotionModel.noise_cov`, both at the previous estimate (filterpy's own ``predict`` is
   linear, so the filter sets ``x`` and ``P`` itself);
2. update, one measurement row at a time (sequential updates; ``K = 0`` rows skip it): the
   row in measurement space ``z = observed(row, x)`` (for the seed's model this rotates the
   lidar reading with the *predicted* yaw and then treats it as given, as the Lab 3 EKF did),
   ``h(x)`` = :meth:`MeasurementModel.predict`, ``H`` = :meth:`MeasurementModel.jacobian`,
   ``R`` = :meth:`MeasurementModel.noise_cov`, the innovation through
   :meth:`MeasurementModel.residual` (angles wrapped), filterpy's update (Joseph form);
   the state's angle dimensions are wrapped afterwards.

The step's ``log_likelihood`` is the predictive log-density of its rows,
``sum_k log N(y_k; 0, S_k)`` (the innovation and its covariance of each sequential update).

After every predict and update the covariance goes through
:func:`estimators.covariance.repair_covariance`: symmetrised, eigenvalues floored if it lost
positive definiteness (the step's ``recovered`` flag, counted in ``recoveries``), a
:class:`~estimators.gaussian.FilterDivergence` if it is no longer finite.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from estimators.base import FloatArray, Prior
from estimators.gaussian import (
    FilterDivergence,
    gaussian_log_pdf,
    lift_prior,
    wrap_state,
)
from estimators.kalman_adapter import FilterpyAdapter
from models.base import MeasurementModel, MotionModel


@dataclass(kw_only=True)
class EKF(FilterpyAdapter):
    """Extended Kalman filter composing a motion model and a measurement model.

    Parameters
    ----------
    motion, measurement :
        Model objects (:mod:`models`); the EKF uses ``mean``, ``jacobian`` and ``noise_cov`` of
        the motion model and ``observed``, ``predict``, ``jacobian``, ``noise_cov`` and
        ``residual`` of the measurement model. Any models implementing :mod:`models.base` work.
    """

    label: ClassVar[str] = "ekf"
    motion: MotionModel
    measurement: MeasurementModel
    _kf: ExtendedKalmanFilter = field(init=False, repr=False)
    _repaired: bool = field(init=False, default=False, repr=False)

    def __post_init__(self) -> None:
        self._kf = ExtendedKalmanFilter(dim_x=self.state_space.dim, dim_z=self.measurement.dim)

    def reset(self, prior: Prior, rng: np.random.Generator) -> None:
        x, p = lift_prior(prior, self.state_space)
        self._kf.x = x
        self._kf.P = p

    def predict(self, dt: float, control: FloatArray) -> None:
        """The nonlinear prediction step (``x = f(x)``, ``P = F P F^T + Q``)."""
        x = self.x
        f = self.motion.jacobian(x, control, dt)
        q = self.motion.noise_cov(x, control, dt)
        kf = self._kf
        kf.x = wrap_state(self.state_space, self.motion.mean(x[None, :], control, dt)[0])
        kf.P = self._checked(f @ self.P @ f.T + q, "ekf predict")
        kf.x_prior, kf.P_prior = kf.x.copy(), kf.P.copy()

    def update_row(self, row: FloatArray, redraw: bool = False) -> float:
        """One sequential update with one measurement row; returns ``log N(y; 0, S)``.

        ``redraw`` is unused: the EKF relinearises at the current estimate for every row.
        """
        kf, meas = self._kf, self.measurement
        x = self.x
        z = np.asarray(meas.observed(row, x[None, :])[0], dtype=np.float64)
        r = meas.noise_cov(row)
        if not (np.isfinite(z).all() and np.isfinite(r).all()):
            raise FilterDivergence("ekf update: the measurement model gave a non-finite z or R")
        try:
            kf.update(
                z,
                HJacobian=lambda s: meas.jacobian(np.asarray(s).reshape(-1), row),
                Hx=lambda s: meas.predict(np.asarray(s).reshape(1, -1), row)[0],
                R=r,
                residual=meas.residual,
            )
        except np.linalg.LinAlgError:
            raise FilterDivergence("ekf update: the innovation covariance is singular") from None
        kf.x = wrap_state(self.state_space, np.asarray(kf.x).reshape(-1))
        kf.P = self._checked(np.asarray(kf.P), "ekf update")
        return gaussian_log_pdf(np.asarray(kf.y), np.asarray(kf.S))
