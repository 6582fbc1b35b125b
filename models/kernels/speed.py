"""Kernels of the speed-state motion and the Lab 3 IMU motion.

Recommended import: ``from models.kernels import speed`` (numba; imported by the engine).

Same conventions as :mod:`models.kernels.seed`; they mirror
:meth:`models.motion.SpeedStateMotion.sample` (draws ``Z[0..3]``: x, y, yaw, speed) and
:meth:`models.motion.ImuAccelMotion.sample` (draws ``Z[0..2]``: a_x, a_y, yaw). The speed
state's :meth:`~models.motion.SpeedStateMotion.mean` and
:meth:`~models.motion.SpeedStateMotion.noise_cov` have kernels too (:func:`speed_mean`,
:func:`speed_noise`: what the linearised proposal needs, :mod:`estimators.compiled.proposal`);
the IMU model's noise enters through the yaw, not additively, and has none.
"""

from __future__ import annotations

import math

from models.kernels.common import kernel, wrap_floor
from models.kernels.vmath import vsincos

SPEED_UNIFORMS, SPEED_NORMALS = 0, 4
IMU_UNIFORMS, IMU_NORMALS = 0, 3
#: Rows of ``src`` the samplers read: the speed state's x, y and v (its yaw is the compass's);
#: the IMU state's seven rows, not the cos/sin rows (its yaw is the compass's too).
SPEED_READS = (0, 1, 3)
IMU_READS = (0, 1, 2, 3, 4, 5, 6)


@kernel
def speed_prepare(rec, ctrl, dt, sv):
    """Per step: ``cos c, sin c, wrap(c), dt, sqrt(max(dt, 0))`` of the compass yaw ``c``."""
    c = ctrl[0, 0]
    sv[0] = math.cos(c)
    sv[1] = math.sin(c)
    sv[2] = wrap_floor(c)
    sv[3] = dt
    sv[4] = math.sqrt(max(dt, 0.0))


@kernel
def speed_sample(rec, sv, src, s0, dst, d0, m, U, Z):
    """Rows: x, y, yaw, v, cos(yaw), sin(yaw)."""
    cc = sv[0]
    sc = sv[1]
    wc = sv[2]
    dt = sv[3]
    spos = rec.sigma_pos * sv[4]
    sspd = rec.sigma_speed * sv[4]
    syaw = rec.sigma_yaw
    sx = src[0, s0 : s0 + m]
    sy = src[1, s0 : s0 + m]
    sv_ = src[3, s0 : s0 + m]
    px = dst[0, d0 : d0 + m]
    py = dst[1, d0 : d0 + m]
    pt = dst[2, d0 : d0 + m]
    pv = dst[3, d0 : d0 + m]
    pc = dst[4, d0 : d0 + m]
    ps = dst[5, d0 : d0 + m]
    z0 = Z[0]
    z1 = Z[1]
    z2 = Z[2]
    z3 = Z[3]
    for j in range(m):
        v = sv_[j]
        px[j] = (sx[j] + v * cc * dt) + spos * z0[j]
        py[j] = (sy[j] + v * sc * dt) + spos * z1[j]
        pv[j] = v + sspd * z3[j]
        yaw = wrap_floor(wc + syaw * z2[j])
        pt[j] = yaw
        s, c = vsincos(yaw)
        pc[j] = c
        ps[j] = s


@kernel
def speed_mean(rec, sv, src, s0, dst, d0, m):
    """The noise-free move (:meth:`models.motion.SpeedStateMotion.mean`), with the cos/sin
    rows of its yaw; reads the rows ``SPEED_READS`` of ``src``."""
    cc = sv[0]
    sc = sv[1]
    wc = sv[2]
    dt = sv[3]
    sn, cs = vsincos(wc)
    sx = src[0, s0 : s0 + m]
    sy = src[1, s0 : s0 + m]
    sv_ = src[3, s0 : s0 + m]
    px = dst[0, d0 : d0 + m]
    py = dst[1, d0 : d0 + m]
    pt = dst[2, d0 : d0 + m]
    pv = dst[3, d0 : d0 + m]
    pc = dst[4, d0 : d0 + m]
    ps = dst[5, d0 : d0 + m]
    for j in range(m):
        v = sv_[j]
        px[j] = sx[j] + v * cc * dt
        py[j] = sy[j] + v * sc * dt
        pv[j] = v
        pt[j] = wc
        pc[j] = cs
        ps[j] = sn


@kernel
def speed_noise(rec, sv, q):
    """The step's noise covariance ``q`` (:meth:`models.motion.SpeedStateMotion.noise_cov`),
    the same for every particle."""
    d = max(sv[3], 0.0)
    for a in range(4):
        for b in range(4):
            q[a, b] = 0.0
    q[0, 0] = rec.sigma_pos * rec.sigma_pos * d
    q[1, 1] = rec.sigma_pos * rec.sigma_pos * d
    q[2, 2] = rec.sigma_yaw * rec.sigma_yaw
    q[3, 3] = rec.sigma_speed * rec.sigma_speed * d


@kernel
def imu_prepare(rec, ctrl, dt, sv):
    """Per step: the lab's control ``a_x, a_y, yaw`` and the step ``h`` (``fixed_dt``)."""
    sv[0] = ctrl[0, 1]
    sv[1] = ctrl[0, 2]
    sv[2] = ctrl[0, 0]
    sv[3] = rec.fixed_dt if (rec.fixed_dt > 0.0 and dt > 0.0) else dt


@kernel
def imu_sample(rec, sv, src, s0, dst, d0, m, U, Z):
    """Rows: x_dot, x, y_dot, y, theta_dot, theta, theta_prev, cos(theta), sin(theta)."""
    ax0 = sv[0]
    ay0 = sv[1]
    yaw0 = sv[2]
    h = sv[3]
    sxd = src[0, s0 : s0 + m]
    sx = src[1, s0 : s0 + m]
    syd = src[2, s0 : s0 + m]
    sy = src[3, s0 : s0 + m]
    std = src[4, s0 : s0 + m]
    sth = src[5, s0 : s0 + m]
    stp = src[6, s0 : s0 + m]
    pxd = dst[0, d0 : d0 + m]
    px = dst[1, d0 : d0 + m]
    pyd = dst[2, d0 : d0 + m]
    py = dst[3, d0 : d0 + m]
    ptd = dst[4, d0 : d0 + m]
    pth = dst[5, d0 : d0 + m]
    ptp = dst[6, d0 : d0 + m]
    pc = dst[7, d0 : d0 + m]
    ps = dst[8, d0 : d0 + m]
    z0 = Z[0]
    z1 = Z[1]
    z2 = Z[2]
    sd_ax = rec.sd_ax
    sd_ay = rec.sd_ay
    sd_yaw = rec.sd_yaw
    for j in range(m):
        xd = sxd[j]
        x = sx[j]
        yd = syd[j]
        y = sy[j]
        td = std[j]
        th = sth[j]
        tp = stp[j]
        ax = ax0 + z0[j] * sd_ax
        ay = ay0 + z1[j] * sd_ay
        yaw = yaw0 + z2[j] * sd_yaw
        s, c = vsincos(yaw)
        pxd[j] = xd + (ax * c - ay * s) * h
        px[j] = x + xd * h
        pyd[j] = yd + (ax * s + ay * c) * h
        py[j] = y + yd * h
        ptd[j] = wrap_floor(th - tp) / h if h > 0.0 else td
        pth[j] = wrap_floor(yaw)
        ptp[j] = th
        pc[j] = c
        ps[j] = s
