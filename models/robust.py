"""Robust likelihoods: any measurement model, with heavy tails for outliers.

Recommended import: ``from models.robust import RobustMeasurement``.

A lidar sometimes reports a wrong detection metres away from the pylon. Under a Gaussian
likelihood such a row is so improbable for every particle that the whole weight goes to the
few particles nearest to the wrong reading, and the belief is dragged off (or, for a
likelihood that reaches ``-inf``, degenerates). :class:`RobustMeasurement` wraps any
:class:`~models.base.MeasurementModel` and replaces its per-row likelihood with

* ``kind="mixture"``: ``p(z | x) = (1 - eps) p_base(z | x) + eps u``, the Gaussian mixed with a
  uniform density ``u`` of wrong detections over a ball of radius ``outlier_radius`` in the
  measurement space (``u = 1 / (pi R^2)`` for the seed's 2-D offsets); this is the
  ``p_rand`` term of the beam model (Thrun et al., *Probabilistic Robotics*, Sec. 6.3);
* ``kind="student_t"``: a multivariate Student-t with ``dof`` degrees of freedom and the base
  model's noise covariance as scale matrix.

Both are computed on the log scale. Everything else (``observed``, ``predict``, ``jacobian``,
``noise_cov``, ``residual``) is the base model's, so the EKF and UKF built on the same object
are unchanged: the robust likelihood only changes particle weights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple

import numpy as np

from models.base import LOG_2PI, CompilableMeasurement, FloatArray, MeasurementModel, inherits
from models.errors import ModelError
from models.kernels.records import (
    GaussianLikelihood,
    MeasurementKernel,
    MixtureLikelihood,
    StudentTLikelihood,
)


def mix_outliers(
    log_likelihood: FloatArray, outlier_prob: float, log_outlier_density: float
) -> FloatArray:
    """``log((1 - eps) p + eps u)`` from ``log p`` (any shape), ``eps`` and ``log u``.

    The one implementation of the outlier mixture (the ``p_rand`` term of the beam model); NaN
    log-likelihoods count as impossible under the base model, so only the outlier term is left.
    """
    ll = np.asarray(log_likelihood, dtype=np.float64)
    ll = np.where(np.isnan(ll), -np.inf, ll)
    return np.asarray(
        np.logaddexp(math.log1p(-outlier_prob) + ll, math.log(outlier_prob) + log_outlier_density)
    )


def ball_volume(dim: int, radius: float) -> float:
    """Volume of a ``dim``-dimensional ball of ``radius`` (``pi r^2`` for ``dim = 2``)."""
    return float(math.pi ** (dim / 2) * radius**dim / math.gamma(dim / 2 + 1))


@dataclass(frozen=True, kw_only=True)
class RobustMeasurement:
    """A measurement model with a robust (heavy-tailed) likelihood; see the module docstring.

    Parameters
    ----------
    base : MeasurementModel
        The model whose geometry and Gaussian noise are kept.
    kind : "mixture" or "student_t"
    outlier_prob : float
        Mixture weight ``eps`` of the uniform outlier density, in (0, 1).
    outlier_radius : float
        Radius (measurement units, m for the seed) of the ball over which wrong detections are
        uniform.
    dof : float
        Degrees of freedom of the Student-t (> 0; smaller is heavier-tailed).
    """

    base: MeasurementModel
    kind: Literal["mixture", "student_t"] = "mixture"
    outlier_prob: float = 0.05
    outlier_radius: float = 10.0
    dof: float = 3.0
    dim: int = field(init=False)
    angle_indices: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "dim", int(self.base.dim))
        object.__setattr__(self, "angle_indices", tuple(self.base.angle_indices))
        if self.kind not in ("mixture", "student_t"):
            raise ModelError(f"likelihood kind must be 'mixture' or 'student_t', got {self.kind!r}")
        if not 0 < self.outlier_prob < 1:
            raise ModelError(f"likelihood.outlier_prob must be in (0, 1), got {self.outlier_prob}")
        if not (np.isfinite(self.outlier_radius) and self.outlier_radius > 0):
            raise ModelError(f"likelihood.outlier_radius must be > 0, got {self.outlier_radius}")
        if not (np.isfinite(self.dof) and self.dof > 0):
            raise ModelError(f"likelihood.dof must be > 0, got {self.dof}")
        own = float(getattr(self.base, "outlier_prob", 0.0) or 0.0)
        if self.kind == "mixture" and own > 0:
            raise ModelError(
                f"the measurement model already mixes in outliers (measurement.outlier_prob="
                f"{own}); use likelihood=gaussian, or measurement.outlier_prob=0 with "
                "likelihood=mixture"
            )

    # -- the base model's geometry ------------------------------------------------------------

    def __getattr__(self, name: str) -> Any:
        # Anything else the base model declares (``gate_nis`` for the Kalman filters' gate,
        # ``max_range``, ...) is the base model's.
        if name.startswith("__") or name == "base":
            raise AttributeError(name)
        return getattr(object.__getattribute__(self, "base"), name)

    def observed(self, row: FloatArray, states: FloatArray) -> FloatArray:
        return self.base.observed(row, states)

    def predict(self, states: FloatArray, row: FloatArray) -> FloatArray:
        return self.base.predict(states, row)

    def jacobian(self, state: FloatArray, row: FloatArray) -> FloatArray:
        return self.base.jacobian(state, row)

    def noise_cov(self, row: FloatArray) -> FloatArray:
        return self.base.noise_cov(row)

    def residual(self, a: FloatArray, b: FloatArray) -> FloatArray:
        return self.base.residual(a, b)

    # -- the robust likelihood ----------------------------------------------------------------

    @property
    def log_outlier_density(self) -> float:
        """``log u``: the uniform density of a wrong detection.

        A base model that declares its own outlier density (``log_outlier_density``, e.g.
        range-bearing's uniform over ``[0, max_range) x [-pi, pi)``) keeps it; otherwise it is
        uniform over a ball of ``outlier_radius`` in the measurement space.
        """
        own = getattr(self.base, "log_outlier_density", None)
        if own is not None:
            return float(own)
        return -math.log(ball_volume(self.dim, self.outlier_radius))

    def measurement_kernel(self) -> MeasurementKernel | None:
        """The base model's kernel record with this likelihood's (:mod:`models.kernels.robust`);
        ``None`` if the base has no kernel (or, for the Student-t, no Gaussian normaliser)."""
        base = self.base
        if not isinstance(base, CompilableMeasurement) or not inherits(
            self, RobustMeasurement, "log_likelihood", "_student_t", "log_outlier_density"
        ):
            return None
        kernel = base.measurement_kernel()
        if kernel is None or not isinstance(kernel.likelihood, GaussianLikelihood):
            return None
        if self.kind == "mixture":
            lik: NamedTuple = MixtureLikelihood(
                log_keep=math.log1p(-self.outlier_prob),
                log_out=math.log(self.outlier_prob) + self.log_outlier_density,
            )
        else:
            if "log_norm" not in kernel.model._fields:
                return None
            m, nu = self.dim, float(self.dof)
            half_log_det = (
                -float(kernel.model._asdict()["log_norm"]) - 0.5 * m * LOG_2PI
            )  # 0.5 log det R
            const = (
                math.lgamma((nu + m) / 2)
                - math.lgamma(nu / 2)
                - 0.5 * m * math.log(nu * math.pi)
                - half_log_det
            )
            lik = StudentTLikelihood(const=const, half_nu_m=0.5 * (nu + m), inv_nu=1.0 / nu)
        return kernel._replace(likelihood=lik)

    def log_likelihood(self, rows: FloatArray, states: FloatArray) -> FloatArray:
        states = np.asarray(states, dtype=np.float64)
        total = np.zeros(states.shape[0])
        for row in np.atleast_2d(np.asarray(rows, dtype=np.float64)):
            if self.kind == "mixture":
                ll = self.base.log_likelihood(row[None, :], states)
                total += mix_outliers(ll, self.outlier_prob, self.log_outlier_density)
            else:
                total += self._student_t(row, states)
        return total

    def _student_t(self, row: FloatArray, states: FloatArray) -> FloatArray:
        m, nu = self.dim, self.dof
        r = self.residual(self.observed(row, states), self.predict(states, row))
        chol = np.linalg.cholesky(self.noise_cov(row))
        sol = np.linalg.solve(chol, r.T)
        d2 = np.sum(sol * sol, axis=0)
        log_det = 2.0 * float(np.sum(np.log(np.diag(chol))))
        const = (
            math.lgamma((nu + m) / 2)
            - math.lgamma(nu / 2)
            - 0.5 * m * math.log(nu * math.pi)
            - 0.5 * log_det
        )
        return np.asarray(const - 0.5 * (nu + m) * np.log1p(d2 / nu))
