"""Range and bearing to landmarks with known identities (MRCLAM's camera).

Recommended import: ``from models.range_bearing import RangeBearingMeasurement``.

A row is ``[landmark_index, range, bearing]`` (the index is the row of the landmark in the
scenario's ``landmarks``; range in m, bearing in rad in the robot frame, CCW positive). For a pose
``(x, y, yaw)`` and a landmark ``(lx, ly)``::

    h(x) = ( sqrt(dx^2 + dy^2),  wrap(atan2(dy, dx) - yaw) ),   (dx, dy) = (lx - x, ly - y)

    H = [[-dx/r,   -dy/r,    0],
         [ dy/r^2, -dx/r^2, -1]]

The bearing residual is wrapped. The likelihood is Gaussian with ``diag(sigma_range^2,
sigma_bearing^2)``, made **robust** by a mixture with an outlier density (for the PF): per row
``log((1 - eps) N(z; h(x), R) + eps u)``, with ``u`` uniform over ``[0, max_range] x [-pi, pi)``.
A wrong row (a misread barcode, a reflection) then costs at most ``log(eps u)`` instead of
wiping out the particles near the truth. For Kalman filters, :meth:`gate` tells which rows have
a normalised innovation squared inside the chi-square gate (``gate_nis``, 2 dof) and so should be
used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from models.angles import wrap, wrap_fast, wrapped_residual
from models.base import LOG_2PI, POSE_SPACE, FloatArray, StateSpace, inherits
from models.errors import ModelError
from models.kernels.records import MeasurementKernel, RangeBearingRecord
from models.robust import mix_outliers


@dataclass(frozen=True, kw_only=True)
class RangeBearingMeasurement:
    """Range-bearing to identified landmarks (see the module docstring).

    Parameters
    ----------
    landmarks : (L, 2) array-like
        Landmark positions, global frame, m.
    sigma_range : float
        m. It also absorbs the per-landmark range biases (about 0.1 m on MRCLAM).
    sigma_bearing : float
        rad.
    outlier_prob : float
        ``eps`` of the robust mixture (0 = plain Gaussian).
    max_range : float
        m, support of the outlier density.
    gate_nis : float
        Chi-square (2 dof) gate on the normalised innovation squared, for Kalman filters
        (13.8 = 99.9 %).
    """

    #: The sensor suite (``Episode.kind``) this model is written for.
    episode_kind: ClassVar[str] = "odometry_range_bearing"

    landmarks: tuple[tuple[float, float], ...]
    sigma_range: float = 0.15
    sigma_bearing: float = 0.05
    outlier_prob: float = 0.01
    max_range: float = 10.0
    gate_nis: float = 13.8
    state_space: StateSpace = POSE_SPACE
    dim: int = 2
    angle_indices: tuple[int, ...] = (1,)

    def __post_init__(self) -> None:
        lm = np.asarray(self.landmarks, dtype=np.float64)
        if lm.ndim != 2 or lm.shape[1] != 2 or lm.shape[0] < 1 or not np.all(np.isfinite(lm)):
            raise ModelError("measurement.landmarks must be a list of finite [x, y]")
        object.__setattr__(self, "_lm", lm)
        for name in ("sigma_range", "sigma_bearing", "max_range", "gate_nis"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ModelError(f"measurement.{name} must be > 0, got {value}")
        if not 0 <= self.outlier_prob < 1:
            raise ModelError(f"measurement.outlier_prob must be in [0, 1), got {self.outlier_prob}")

    @property
    def landmark_array(self) -> FloatArray:
        lm: FloatArray = object.__getattribute__(self, "_lm")
        return lm

    def _landmark(self, index: FloatArray) -> FloatArray:
        """Landmark positions ``(K, 2)`` of ``(K,)`` row indices (checked)."""
        idx = np.asarray(index, dtype=np.float64)
        lm = self.landmark_array
        i = idx.astype(np.int64)
        if np.any(i != idx) or np.any(i < 0) or np.any(i >= len(lm)):
            raise ModelError(f"range-bearing row: landmark index {idx} is not in 0..{len(lm) - 1}")
        return lm[i]

    def _one_landmark(self, row: FloatArray) -> tuple[float, float]:
        """The landmark of one row, as two floats (the Kalman filters' per-row fast path)."""
        value = float(row[0])
        i = int(value)
        lm = self.landmark_array
        if i != value or not 0 <= i < len(lm):
            raise ModelError(
                f"range-bearing row: landmark index {value} is not in 0..{len(lm) - 1}"
            )
        return float(lm[i, 0]), float(lm[i, 1])

    def observed(self, row: FloatArray, states: FloatArray) -> FloatArray:
        return np.broadcast_to(np.asarray(row, dtype=np.float64)[1:3], (len(states), 2))

    def predict(self, states: FloatArray, row: FloatArray) -> FloatArray:
        ix, iy, iyaw = self.state_space.pose_indices
        lx, ly = self._one_landmark(row)
        dx = lx - states[:, ix]
        dy = ly - states[:, iy]
        return np.stack([np.hypot(dx, dy), wrap(np.arctan2(dy, dx) - states[:, iyaw])], axis=-1)

    def jacobian(self, state: FloatArray, row: FloatArray) -> FloatArray:
        ix, iy, iyaw = self.state_space.pose_indices
        lx, ly = self._one_landmark(row)
        dx = lx - float(state[ix])
        dy = ly - float(state[iy])
        q = max(dx * dx + dy * dy, 1e-12)
        r = math.sqrt(q)
        h = np.zeros((2, self.state_space.dim))
        h[0, ix], h[0, iy] = -dx / r, -dy / r
        h[1, ix], h[1, iy], h[1, iyaw] = dy / q, -dx / q, -1.0
        return h

    def noise_cov(self, row: FloatArray) -> FloatArray:
        return np.diag([self.sigma_range**2, self.sigma_bearing**2])

    def invert(self, rows: FloatArray, states: FloatArray, rng: np.random.Generator) -> FloatArray:
        """Poses consistent with landmark rows, given each state's heading.

        For each of the ``(N, d)`` states one of the ``(K, 3)`` rows is chosen at random; with
        ``r ~ N(range, sigma_range^2)`` and ``b ~ N(bearing, sigma_bearing^2)`` the position
        is ``landmark - r (cos(yaw + b), sin(yaw + b))`` for the state's own yaw (states with
        uniform headings give positions spread around the landmark's circle, each pose
        consistent with the row). Other dimensions are kept. Weighting the result with
        :meth:`log_likelihood` of all the rows picks the poses consistent with every row.
        """
        out = np.array(states, dtype=np.float64)
        z = np.atleast_2d(np.asarray(rows, dtype=np.float64))
        if z.shape[0] == 0 or out.shape[0] == 0:
            return out
        n = out.shape[0]
        ix, iy, iyaw = self.state_space.pose_indices
        pick = z[rng.integers(0, z.shape[0], size=n)]
        lm = self._landmark(pick[:, 0])
        r = np.abs(pick[:, 1] + self.sigma_range * rng.standard_normal(n))
        b = pick[:, 2] + self.sigma_bearing * rng.standard_normal(n)
        direction = out[:, iyaw] + b
        out[:, ix] = lm[:, 0] - r * np.cos(direction)
        out[:, iy] = lm[:, 1] - r * np.sin(direction)
        return out

    def residual(self, a: FloatArray, b: FloatArray) -> FloatArray:
        return wrapped_residual(a, b, self.angle_indices)

    @property
    def log_outlier_density(self) -> float:
        """``log u`` of a wrong detection: uniform over ``[0, max_range) x [-pi, pi)``."""
        return -math.log(2.0 * math.pi * self.max_range)

    def check_rows(self, rows: FloatArray) -> None:
        """Raise :class:`ModelError` if a ``(K, 3)`` row names no landmark (the compiled
        kernel reads the landmark of each row unchecked)."""
        idx = np.asarray(rows, dtype=np.float64).reshape(-1, 3)[:, 0]
        bad = (idx != np.floor(idx)) | (idx < 0) | (idx >= len(self.landmark_array))
        if np.any(bad):
            self._one_landmark(np.array([idx[np.argmax(bad)]]))  # raises, naming the index

    def measurement_kernel(self) -> MeasurementKernel | None:
        """The compiled kernel's records (:mod:`models.kernels.range_bearing`), unless a
        subclass changed the likelihood."""
        if not inherits(self, RangeBearingMeasurement, "log_likelihood", "_landmark"):
            return None
        ix, iy, iyaw = self.state_space.pose_indices
        eps = float(self.outlier_prob)
        record = RangeBearingRecord(
            landmarks=np.ascontiguousarray(self.landmark_array, dtype=np.float64),
            sigma_range=float(self.sigma_range),
            sigma_bearing=float(self.sigma_bearing),
            ix=int(ix),
            iy=int(iy),
            iyaw=int(iyaw),
            log_norm=float(-LOG_2PI - np.log(self.sigma_range * self.sigma_bearing)),
            log_keep=float(math.log1p(-eps)),
            log_out=float(math.log(eps) + self.log_outlier_density) if eps > 0 else -math.inf,
        )
        return MeasurementKernel(model=record, check_rows=self.check_rows)

    def log_likelihood(self, rows: FloatArray, states: FloatArray) -> FloatArray:
        """Robust log-likelihood summed over the ``(K, 3)`` rows, vectorised: ``(N,)``."""
        states = np.asarray(states, dtype=np.float64)
        z = np.atleast_2d(np.asarray(rows, dtype=np.float64))
        if z.shape[0] == 0:
            return np.zeros(states.shape[0])
        ix, iy, iyaw = self.state_space.pose_indices
        lm = self._landmark(z[:, 0])  # (K, 2)
        dx = lm[None, :, 0] - states[:, ix, None]  # (N, K)
        dy = lm[None, :, 1] - states[:, iy, None]
        er = (z[None, :, 1] - np.hypot(dx, dy)) / self.sigma_range
        eb = wrap_fast(z[None, :, 2] - np.arctan2(dy, dx) + states[:, iyaw, None])
        eb = eb / self.sigma_bearing
        log_norm = -LOG_2PI - np.log(self.sigma_range * self.sigma_bearing)
        ll = log_norm - 0.5 * (er * er + eb * eb)
        if self.outlier_prob > 0:
            ll = mix_outliers(ll, self.outlier_prob, self.log_outlier_density)
        return np.asarray(np.sum(ll, axis=1))
