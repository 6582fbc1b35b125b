"""A unicycle driven by odometry segments, integrated once per filter step.

Recommended import: ``from models.odometry import UnicycleOdometry``.

The control of a step is a ``(K, 3)`` array of segments ``[dt_j, v_j, w_j]`` (velocity commands
held over ``dt_j`` seconds; ``sum(dt_j)`` is the step's ``dt``). A unicycle's motion over the
segments, expressed in the frame of the start pose, does not depend on the start pose, so the
segments are integrated **once per step** (exact arcs, vectorised over the segments) into a
relative motion ``delta = (dx, dy, dyaw)`` and its covariance ``Sigma``, and then applied to all
``N`` states in one vectorised operation::

    x' = x + cos(yaw) dx - sin(yaw) dy ,   y' = y + sin(yaw) dx + cos(yaw) dy ,   yaw' = yaw + dyaw

The cost of a step is O(K + N), not O(K N): it scales with the measurement updates, not the
odometry rate.

Calibration: the segments' commands are scaled first (``scale_v v``, ``scale_w w``; 1 by
default), for odometry that logs the commands rather than the motion.

Noise: each segment's distance ``v dt`` and turn ``w dt`` get independent zero-mean errors of
variance ``sigma_v^2 dt + alpha_v^2 |v dt|`` and ``sigma_w^2 dt + alpha_w^2 |w dt| +
alpha_vw^2 |v dt|`` (white-noise densities plus terms that grow with the motion). Both are
additive over time, so cutting a segment in two does not change the noise: the model does not
depend on the odometry rate. The errors are propagated linearly to the end of the step::

    Sigma = sum_j var_d_j a_j a_j^T + var_w_j (b_j b_j^T + c_j^2 / 12 n_j n_j^T)
    a_j = (cos m_j, sin m_j, 0),  b_j = (-(y_K - ym_j), x_K - xm_j, 1),
    n_j = (-sin m_j, cos m_j, 0)

with ``m_j`` the segment's mid heading, ``(xm_j, ym_j)`` its mid point in the start frame and
``c_j`` its chord (a turn error at segment ``j`` rotates everything after it; the last term
spreads it along the segment, so that splitting a segment leaves ``Sigma`` unchanged).
The PF samples ``delta_i ~ N(delta, Sigma)``; the EKF/UKF use ``mean``, ``jacobian`` and
``noise_cov = G Sigma G^T`` with ``G = blockdiag(R(yaw), 1)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from models.angles import wrap_fast
from models.base import POSE_SPACE, FloatArray, StateSpace, inherits
from models.errors import ModelError
from models.kernels.records import UnicycleRecord


def integrate_segments(
    segments: FloatArray,
    var_d: FloatArray | None = None,
    var_w: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Relative motion ``(3,)`` over ``(K, 3)`` segments and its ``(3, 3)`` covariance.

    ``var_d``/``var_w`` are the per-segment variances of the distance and turn errors (zero
    covariance when omitted).
    """
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 3)
    if seg.shape[0] == 0:
        return np.zeros(3), np.zeros((3, 3))
    dt, v, w = seg[:, 0], seg[:, 1], seg[:, 2]
    dd = v * dt
    dth = w * dt
    heading = np.concatenate([[0.0], np.cumsum(dth)])
    mid = heading[:-1] + 0.5 * dth
    chord = dd * np.sinc(dth / (2.0 * np.pi))  # exact arc chord: dd * sin(dth/2) / (dth/2)
    px = np.concatenate([[0.0], np.cumsum(chord * np.cos(mid))])
    py = np.concatenate([[0.0], np.cumsum(chord * np.sin(mid))])
    delta = np.array([px[-1], py[-1], heading[-1]])
    if var_d is None or var_w is None:
        return delta, np.zeros((3, 3))
    a = np.column_stack([np.cos(mid), np.sin(mid), np.zeros_like(mid)])
    xm = 0.5 * (px[:-1] + px[1:])
    ym = 0.5 * (py[:-1] + py[1:])
    b = np.column_stack([-(py[-1] - ym), px[-1] - xm, np.ones_like(xm)])
    perp = np.column_stack([-np.sin(mid), np.cos(mid), np.zeros_like(mid)])
    spread = var_w * chord**2 / 12.0
    cov = (
        (a * var_d[:, None]).T @ a + (b * var_w[:, None]).T @ b + (perp * spread[:, None]).T @ perp
    )
    return delta, 0.5 * (cov + cov.T)


def _psd_cholesky(
    a00: float, a01: float, a02: float, a11: float, a12: float, a22: float
) -> FloatArray:
    """Lower-triangular ``L`` with ``L L^T = A`` for a 3x3 PSD ``A`` (singular allowed)."""
    tiny = 1e-300
    l00 = math.sqrt(a00) if a00 > tiny else 0.0
    l10 = a01 / l00 if l00 > 0 else 0.0
    l20 = a02 / l00 if l00 > 0 else 0.0
    r11 = a11 - l10 * l10
    l11 = math.sqrt(r11) if r11 > tiny else 0.0
    l21 = (a12 - l20 * l10) / l11 if l11 > 0 else 0.0
    r22 = a22 - l20 * l20 - l21 * l21
    l22 = math.sqrt(r22) if r22 > tiny else 0.0
    return np.array([[l00, 0.0, 0.0], [l10, l11, 0.0], [l20, l21, l22]])


@dataclass(frozen=True, kw_only=True)
class UnicycleOdometry:
    """Unicycle motion from ``(K, 3)`` odometry segments ``[dt, v, w]`` (see module docstring).

    Parameters
    ----------
    sigma_v : float
        Distance-error density, m/sqrt(s) (variance ``sigma_v^2 dt``).
    sigma_w : float
        Turn-error density, rad/sqrt(s).
    alpha_v : float
        Distance error growing with the distance travelled, sqrt(m) (variance ``alpha_v^2 |d|``).
    alpha_w : float
        Turn error growing with the angle turned, sqrt(rad).
    alpha_vw : float
        Turn error growing with the distance travelled, rad/sqrt(m).
    scale_v, scale_w : float
        Calibration factors: the robot moves ``scale_v * v`` and turns ``scale_w * w`` for a
        logged command ``(v, w)`` (1 = the odometry is right; :mod:`datasets.calibration`
        estimates ``scale_v`` from a log with truth). The noise terms apply to the scaled
        motion.
    """

    #: The sensor suite (``Episode.kind``) this model is written for.
    episode_kind: ClassVar[str] = "odometry_range_bearing"

    sigma_v: float = 0.01
    sigma_w: float = 0.02
    alpha_v: float = 0.05
    alpha_w: float = 0.1
    alpha_vw: float = 0.05
    scale_v: float = 1.0
    scale_w: float = 1.0
    state_space: StateSpace = field(default=POSE_SPACE)
    _cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("sigma_v", "sigma_w", "alpha_v", "alpha_w", "alpha_vw"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ModelError(f"motion.{name} must be >= 0, got {value}")
        for name in ("scale_v", "scale_w"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0 < value <= 10):
                raise ModelError(f"motion.{name} must be in (0, 10], got {value}")
        if self.state_space.dim != 3:
            raise ModelError("the unicycle model tracks the pose [x, y, yaw] only")

    def relative_motion(self, control: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(delta, Sigma, L)`` for one step's segments (``L L^T = Sigma``); cached per control.

        A scalar loop over the segments (a step has ~10 of them; numpy's per-call overhead
        would dominate), accumulating the covariance in one pass through the expanded form of
        ``sum_j var_w_j b_j b_j^T`` (moments of the mid points). :func:`integrate_segments` is
        the vectorised reference it is tested against.
        """
        cache = self._cache
        if cache.get("control") is control:
            return cache["delta"], cache["cov"], cache["chol"]
        seg = np.asarray(control, dtype=np.float64)
        if seg.size and (seg.ndim != 2 or seg.shape[1] != 3):
            raise ModelError(f"unicycle control must be (K, 3) [dt, v, w], got {seg.shape}")
        sv2, sw2 = self.sigma_v**2, self.sigma_w**2
        av2, aw2, avw2 = self.alpha_v**2, self.alpha_w**2, self.alpha_vw**2
        x = y = th = 0.0
        dxx = dxy = dyy = 0.0  # sum var_d a a^T (x-y block; a has no yaw part)
        s0 = sx = sy = sxx = syy = sxy = 0.0  # moments of var_w over the mid points
        for dt, v, w in seg.reshape(-1, 3).tolist():
            if dt < 0:
                raise ModelError("unicycle control: a segment has a negative dt")
            dd = self.scale_v * v * dt
            dth = self.scale_w * w * dt
            mid = th + 0.5 * dth
            half = 0.5 * dth
            chord = dd * (math.sin(half) / half) if abs(half) > 1e-9 else dd
            c, s = math.cos(mid), math.sin(mid)
            nx, ny = x + chord * c, y + chord * s
            var_d = sv2 * dt + av2 * abs(dd)
            var_w = sw2 * dt + aw2 * abs(dth) + avw2 * abs(dd)
            # Along-track error, plus the spread of the turn error's lever arm along the segment
            # (a turn error anywhere in the segment, not only at its middle: chord^2 / 12).
            spread = var_w * chord * chord / 12.0
            dxx += var_d * c * c + spread * s * s
            dxy += (var_d - spread) * c * s
            dyy += var_d * s * s + spread * c * c
            xm, ym = 0.5 * (x + nx), 0.5 * (y + ny)
            s0 += var_w
            sx += var_w * xm
            sy += var_w * ym
            sxx += var_w * xm * xm
            syy += var_w * ym * ym
            sxy += var_w * xm * ym
            x, y, th = nx, ny, th + dth
        c00 = dxx + syy - 2.0 * y * sy + y * y * s0
        c11 = dyy + sxx - 2.0 * x * sx + x * x * s0
        c01 = dxy + x * sy - sxy - x * y * s0 + y * sx
        c02 = sy - y * s0
        c12 = x * s0 - sx
        c22 = s0
        delta = np.array([x, y, th])
        cov = np.array([[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]])
        chol = _psd_cholesky(c00, c01, c02, c11, c12, c22)
        cache.clear()
        cache.update(control=control, delta=delta, cov=cov, chol=chol)
        return delta, cov, chol

    @staticmethod
    def _apply(states: FloatArray, delta: FloatArray) -> FloatArray:
        """Compose ``(N, 3)`` poses with ``(N, 3)`` or ``(3,)`` relative motions."""
        yaw = states[:, 2]
        c, s = np.cos(yaw), np.sin(yaw)
        d = np.broadcast_to(delta, states.shape)
        out = np.empty_like(states)
        out[:, 0] = states[:, 0] + c * d[:, 0] - s * d[:, 1]
        out[:, 1] = states[:, 1] + s * d[:, 0] + c * d[:, 1]
        out[:, 2] = wrap_fast(yaw + d[:, 2])
        return out

    def motion_kernel(self) -> UnicycleRecord | None:
        """The compiled kernel's record (:mod:`models.kernels.unicycle`); ``None`` for another
        state space or a subclass that changes :meth:`sample` or :meth:`relative_motion`."""
        if self.state_space != POSE_SPACE or not inherits(
            self, UnicycleOdometry, "sample", "relative_motion", "_apply"
        ):
            return None
        return UnicycleRecord(
            sigma_v=float(self.sigma_v),
            sigma_w=float(self.sigma_w),
            alpha_v=float(self.alpha_v),
            alpha_w=float(self.alpha_w),
            alpha_vw=float(self.alpha_vw),
            scale_v=float(self.scale_v),
            scale_w=float(self.scale_w),
        )

    def sample(
        self, states: FloatArray, control: FloatArray, dt: float, rng: np.random.Generator
    ) -> FloatArray:
        delta, _, chol = self.relative_motion(control)
        noise = rng.standard_normal((states.shape[0], 3)) @ chol.T
        return self._apply(np.asarray(states, dtype=np.float64), delta + noise)

    def mean(self, states: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        delta, _, _ = self.relative_motion(control)
        return self._apply(np.asarray(states, dtype=np.float64), delta)

    def jacobian(self, state: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        delta, _, _ = self.relative_motion(control)
        c, s = np.cos(state[2]), np.sin(state[2])
        return np.array(
            [
                [1.0, 0.0, -s * delta[0] - c * delta[1]],
                [0.0, 1.0, c * delta[0] - s * delta[1]],
                [0.0, 0.0, 1.0],
            ]
        )

    def noise_cov(self, state: FloatArray, control: FloatArray, dt: float) -> FloatArray:
        _, cov, _ = self.relative_motion(control)
        c, s = np.cos(state[2]), np.sin(state[2])
        g = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return np.asarray(g @ cov @ g.T)
