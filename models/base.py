"""Interfaces shared by every estimator: the state space, motion models, measurement models.

Recommended import: ``from models import base``.

Array conventions (everywhere in the project):

* a batch of states is ``(N, d)`` float64, always 2-D: PF particles, UKF sigma points
  ``(2d+1, d)`` and the EKF's single state ``(1, d)`` all go through the same methods;
* a control ``u`` is whatever the motion model documents (a 1-D array for the seed's
  ``[compass_yaw, accel_x, accel_y]``; a ``(K, 3)`` array of odometry segments for a unicycle);
* a measurement is a ``(K, r)`` array of raw *rows* (K = 0 when the sensor saw nothing); the
  measurement model turns a row into its measurement space of dimension ``m``.

The PF uses :meth:`MotionModel.sample` and :meth:`MeasurementModel.log_likelihood`; the EKF and
UKF use :meth:`MotionModel.mean`, :meth:`MotionModel.jacobian`, :meth:`MotionModel.noise_cov`,
:meth:`MeasurementModel.observed`, :meth:`MeasurementModel.predict`,
:meth:`MeasurementModel.jacobian` and :meth:`MeasurementModel.noise_cov` of the *same objects*.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from models.angles import circular_weighted_mean, wrapped_residual
from models.arrays import FloatArray
from models.errors import ModelError

if TYPE_CHECKING:
    from models.kernels.records import MeasurementKernel

LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True, kw_only=True)
class StateSpace:
    """Names and structure of a state vector.

    Parameters
    ----------
    names : tuple of str
        One name per state dimension.
    angle_indices : tuple of int
        Dimensions that are angles (wrapped to ``[-pi, pi)`` in residuals and means).
    pose_indices : (int, int, int)
        Indices of x, y and yaw (the pose that metrics and plots read).
    extra_var : float
        Prior variance of the non-pose dimensions when a state is lifted from a pose.
    """

    names: tuple[str, ...]
    angle_indices: tuple[int, ...] = ()
    pose_indices: tuple[int, int, int] = (0, 1, 2)
    extra_var: float = 1.0
    _lin_mask: NDArray[np.bool_] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        d = len(self.names)
        if any(not 0 <= i < d for i in (*self.angle_indices, *self.pose_indices)):
            raise ModelError(f"state space {self.names}: an index is out of range")
        mask = np.ones(d, dtype=bool)
        mask[list(self.angle_indices)] = False
        object.__setattr__(self, "_lin_mask", mask)

    @property
    def dim(self) -> int:
        return len(self.names)

    def residual(self, a: FloatArray, b: FloatArray) -> FloatArray:
        """``a - b`` with angle dimensions wrapped; broadcasts over leading axes."""
        return wrapped_residual(a, b, self.angle_indices)

    def weighted_mean(self, states: FloatArray, weights: FloatArray) -> FloatArray:
        """Weighted mean of ``(N, d)`` states (circular mean for angles); weights sum to 1."""
        return circular_weighted_mean(states, weights, self.angle_indices)

    def weighted_cov(self, states: FloatArray, weights: FloatArray, mean: FloatArray) -> FloatArray:
        """Weighted covariance of ``(N, d)`` states about ``mean`` (angle residuals wrapped)."""
        r = self.residual(states, mean)
        return np.asarray((r * np.asarray(weights)[:, None]).T @ r)

    def pose(self, states: FloatArray) -> FloatArray:
        """The ``(N, 3)`` poses ``[x, y, yaw]`` of ``(N, d)`` states."""
        return np.asarray(states)[..., list(self.pose_indices)]

    def lift_poses(self, poses: FloatArray) -> FloatArray:
        """States ``(N, d)`` with the given ``(N, 3)`` poses and zeros elsewhere."""
        p = np.atleast_2d(np.asarray(poses, dtype=np.float64))
        out = np.zeros((p.shape[0], self.dim))
        out[:, list(self.pose_indices)] = p
        return out

    def lift_cov(self, pose_cov: FloatArray) -> FloatArray:
        """A ``(d, d)`` covariance with ``pose_cov`` on the pose block, ``extra_var`` elsewhere."""
        cov = np.eye(self.dim) * self.extra_var
        idx = np.asarray(self.pose_indices)
        cov[np.ix_(idx, idx)] = pose_cov
        return cov


POSE_SPACE = StateSpace(names=("x", "y", "yaw"), angle_indices=(2,))


@runtime_checkable
class MotionModel(Protocol):
    """A motion model ``x_t = f(x_{t-1}, u_t, dt) + noise``, vectorised over a leading axis."""

    state_space: StateSpace

    def sample(
        self, states: FloatArray, control: FloatArray, dt: float, rng: np.random.Generator
    ) -> FloatArray:
        """Draw ``(N, d)`` successor states from ``p(x_t | x_{t-1}, u_t)`` (the PF's proposal)."""
        ...

    def mean(self, states: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        """The noise-free transition ``f`` applied to ``(N, d)`` states."""
        ...

    def jacobian(self, state: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        """``df/dx`` at one ``(d,)`` state: ``(d, d)``."""
        ...

    def noise_cov(self, state: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        """Process noise covariance in state space at one ``(d,)`` state: ``(d, d)``."""
        ...


@runtime_checkable
class MeasurementModel(Protocol):
    """A measurement model, one raw row at a time, vectorised over states."""

    dim: int
    angle_indices: tuple[int, ...]

    def observed(self, row: FloatArray, states: FloatArray) -> FloatArray:
        """The raw row expressed in the model's measurement space, per state: ``(N, m)``.

        For most models this is the row itself, broadcast. The seed's model rotates the lidar
        reading into the global frame with each state's yaw (eq. 3, corrected).
        """
        ...

    def predict(self, states: FloatArray, row: FloatArray) -> FloatArray:
        """The expected measurement ``h(x)`` for ``(N, d)`` states: ``(N, m)``."""
        ...

    def jacobian(self, state: FloatArray, row: FloatArray) -> FloatArray:
        """``dh/dx`` at one ``(d,)`` state: ``(m, d)``."""
        ...

    def noise_cov(self, row: FloatArray) -> FloatArray:
        """Measurement noise covariance ``(m, m)`` for this row."""
        ...

    def residual(self, a: FloatArray, b: FloatArray) -> FloatArray:
        """``a - b`` in measurement space, angle components wrapped."""
        ...

    def log_likelihood(self, rows: FloatArray, states: FloatArray) -> FloatArray:
        """``log p(z | x)`` summed over the ``(K, r)`` rows, for ``(N, d)`` states: ``(N,)``."""
        ...


@runtime_checkable
class InvertibleMeasurement(Protocol):
    """A measurement model that can draw states from a measurement (sensor resetting).

    ``invert(rows, states, rng)`` returns the ``(N, d)`` ``states`` with their positions
    replaced by positions consistent with the ``(K, r)`` rows, given each state's heading and
    drawn with the measurement's noise; dimensions the measurement says nothing about are kept.
    The particle filter uses it for measurement-driven initialisation and sensor resetting
    (:mod:`estimators.resetting`).
    """

    def invert(self, rows: FloatArray, states: FloatArray, rng: np.random.Generator) -> FloatArray:
        """States consistent with ``rows`` (see the class docstring)."""
        ...


@runtime_checkable
class CompilableMotion(Protocol):
    """A motion model that may offer a compiled kernel (:mod:`models.kernels`).

    ``motion_kernel()`` returns the model's parameters as a record of
    :mod:`models.kernels.records` whose kernels :mod:`models.kernels.table` lists, or ``None``
    when this instance has none (e.g. a subclass that changes ``sample``, or a state space the
    kernel does not lay out). The compiled particle filter asks this, never the model's type.
    """

    def motion_kernel(self) -> NamedTuple | None:
        """The kernel's parameter record, or ``None``."""
        ...


@runtime_checkable
class CompilableMeasurement(Protocol):
    """A measurement model that may offer a compiled kernel (see :class:`CompilableMotion`).

    ``measurement_kernel()`` returns a :class:`models.kernels.records.MeasurementKernel` (the
    model's record and its likelihood's), or ``None``.
    """

    def measurement_kernel(self) -> MeasurementKernel | None:
        """The kernel's records, or ``None``."""
        ...


def inherits(obj: object, owner: type, *methods: str) -> bool:
    """Whether ``obj``'s class uses ``owner``'s own ``methods`` (a subclass that overrides one
    of them has changed the maths a kernel of ``owner`` implements)."""
    cls = type(obj)
    return all(getattr(cls, m, None) is getattr(owner, m, None) for m in methods)


class GaussianMeasurementModel:
    """Mixin: Gaussian ``log_likelihood`` and wrapped ``residual`` from the row-wise methods.

    Subclasses define ``dim``, ``angle_indices``, ``observed``, ``predict``, ``jacobian`` and
    ``noise_cov``; the likelihood is ``N(observed(z, x); predict(x), noise_cov)``, computed on the
    log scale (never as a product of raw densities).
    """

    dim: int
    angle_indices: tuple[int, ...] = ()

    def observed(self, row: FloatArray, states: FloatArray) -> FloatArray:
        return np.broadcast_to(
            np.asarray(row, dtype=np.float64)[: self.dim], (len(states), self.dim)
        )

    def predict(self, states: FloatArray, row: FloatArray) -> FloatArray:  # pragma: no cover
        raise NotImplementedError

    def noise_cov(self, row: FloatArray) -> FloatArray:  # pragma: no cover
        raise NotImplementedError

    def residual(self, a: FloatArray, b: FloatArray) -> FloatArray:
        return wrapped_residual(a, b, self.angle_indices)

    def log_likelihood(self, rows: FloatArray, states: FloatArray) -> FloatArray:
        states = np.asarray(states, dtype=np.float64)
        total = np.zeros(states.shape[0])
        for row in np.atleast_2d(np.asarray(rows, dtype=np.float64)):
            r = self.residual(self.observed(row, states), self.predict(states, row))
            cov = self.noise_cov(row)
            chol = np.linalg.cholesky(cov)
            sol = np.linalg.solve(chol, r.T)  # (m, N)
            log_det = 2.0 * np.sum(np.log(np.diag(chol)))
            total += -0.5 * (np.sum(sol * sol, axis=0) + log_det + self.dim * LOG_2PI)
        return total
