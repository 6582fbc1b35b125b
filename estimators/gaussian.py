"""Helpers shared by the Gaussian filters (EKF, UKF): priors, log-densities, angle handling.

Recommended import: ``from estimators import gaussian``.

Nothing here knows filterpy: these are the small pieces both Kalman filters need so that they
treat a state space's angles, a measurement model's angles and the prior the same way.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from estimators.base import FloatArray, Prior
from models import angles
from models.base import LOG_2PI, MeasurementModel, StateSpace
from models.errors import EstimationError


class FilterDivergence(EstimationError):
    """A Gaussian filter's covariance stopped being a covariance (not finite, not PD)."""


def lift_prior(prior: Prior, state_space: StateSpace) -> tuple[FloatArray, FloatArray]:
    """The prior's pose Gaussian lifted to the full state: ``(d,)`` mean and ``(d, d)`` cov.

    The non-pose dimensions get mean 0 and variance ``state_space.extra_var``.
    """
    mean, cov = prior.mean_cov()
    x = state_space.lift_poses(mean[None, :])[0]
    p = state_space.lift_cov(cov)
    return wrap_state(state_space, x), p


def wrap_state(state_space: StateSpace, x: FloatArray) -> FloatArray:
    """``x`` with its angle dimensions wrapped to ``[-pi, pi)`` (a copy)."""
    return angles.wrap_components(x, state_space.angle_indices)


def symmetrize(p: FloatArray) -> FloatArray:
    """``(P + P^T) / 2``: keeps round-off from making a covariance asymmetric."""
    return np.asarray(0.5 * (p + p.T))


def gaussian_log_pdf(residual: FloatArray, cov: FloatArray) -> float:
    """``log N(residual; 0, cov)`` through a Cholesky factor (NaN if ``cov`` is not PD)."""
    r = np.asarray(residual, dtype=np.float64).reshape(-1)
    try:
        chol = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        return float("nan")
    sol = np.linalg.solve(chol, r)
    log_det = 2.0 * float(np.sum(np.log(np.diag(chol))))
    return float(-0.5 * (sol @ sol + log_det + r.size * LOG_2PI))


def measurement_mean(
    measurement: MeasurementModel,
) -> Callable[[FloatArray, FloatArray], FloatArray]:
    """A weighted mean in the measurement space (circular for its angle components)."""
    indices = tuple(measurement.angle_indices)

    def mean(points: FloatArray, weights: FloatArray) -> FloatArray:
        return angles.circular_weighted_mean(points, weights, indices)

    return mean


def check_covariance(p: FloatArray, what: str) -> None:
    """Raise :class:`FilterDivergence` if ``p`` has a non-finite entry."""
    if not np.all(np.isfinite(p)):
        raise FilterDivergence(f"{what}: the covariance is no longer finite (the filter diverged)")


def within_gate(
    measurement: MeasurementModel, row: FloatArray, x: FloatArray, p: FloatArray
) -> bool:
    """Whether a row passes the measurement model's chi-square gate at the belief ``(x, P)``.

    Models that declare a ``gate_nis`` attribute (e.g. ``measurement=range_bearing``) gate the
    Kalman filters' updates: a row whose linearised normalised innovation squared
    ``y^T S^-1 y`` (``S = H P H^T + R``) exceeds ``gate_nis`` is an outlier and is skipped.
    Models without one (or ``gate_nis: null``) accept every row.
    """
    gate = getattr(measurement, "gate_nis", None)
    if gate is None:
        return True
    nis = linearised_nis(measurement, row, x, p)
    return bool(np.isfinite(nis) and nis <= float(gate))


def linearised_nis(
    measurement: MeasurementModel, row: FloatArray, x: FloatArray, p: FloatArray
) -> float:
    """The NIS ``y^T S^-1 y`` of one row at the belief ``(x, P)``, linearised as the EKF does:
    ``y`` the wrapped innovation at ``x``, ``S = H P H^T + R`` (NaN if ``S`` is singular)."""
    xs = np.asarray(x, dtype=np.float64).reshape(1, -1)
    h = measurement.jacobian(xs[0], row)
    s = h @ np.asarray(p, dtype=np.float64) @ h.T + measurement.noise_cov(row)
    y = measurement.residual(measurement.observed(row, xs)[0], measurement.predict(xs, row)[0])
    return nis_of(y, s)


def nis_of(residual: FloatArray, s: FloatArray) -> float:
    """``y^T S^-1 y`` of an innovation and its covariance (NaN if ``S`` is singular)."""
    y = np.asarray(residual, dtype=np.float64).reshape(-1)
    try:
        return float(y @ np.linalg.solve(np.asarray(s, dtype=np.float64), y))
    except np.linalg.LinAlgError:
        return float("nan")
