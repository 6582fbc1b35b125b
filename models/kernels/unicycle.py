"""Kernels of the unicycle driven by odometry segments (:mod:`models.odometry`).

Recommended import: ``from models.kernels import unicycle`` (numba; imported by the engine).

:func:`unicycle_prepare` integrates a step's ``(K, 3)`` segments ``[dt, v, w]`` once (the
scalar loop of :meth:`models.odometry.UnicycleOdometry.relative_motion`: the relative motion
and the Cholesky factor of its covariance); :func:`unicycle_sample` applies
``delta + L z`` (draws ``Z[0..2]``) to every particle. Same conventions as
:mod:`models.kernels.seed`.
"""

from __future__ import annotations

import math

from models.kernels.common import kernel, wrap_floor
from models.kernels.vmath import vsincos

UNICYCLE_UNIFORMS, UNICYCLE_NORMALS = 0, 3


@kernel
def _psd_cholesky(a00, a01, a02, a11, a12, a22, sv):
    """``L`` of a 3x3 PSD matrix into ``sv[3:9]`` (l00, l10, l11, l20, l21, l22)."""
    tiny = 1e-300
    l00 = math.sqrt(a00) if a00 > tiny else 0.0
    l10 = a01 / l00 if l00 > 0 else 0.0
    l20 = a02 / l00 if l00 > 0 else 0.0
    r11 = a11 - l10 * l10
    l11 = math.sqrt(r11) if r11 > tiny else 0.0
    l21 = (a12 - l20 * l10) / l11 if l11 > 0 else 0.0
    r22 = a22 - l20 * l20 - l21 * l21
    l22 = math.sqrt(r22) if r22 > tiny else 0.0
    sv[3] = l00
    sv[4] = l10
    sv[5] = l11
    sv[6] = l20
    sv[7] = l21
    sv[8] = l22


@kernel
def unicycle_prepare(rec, ctrl, dt, sv):
    """Per step: ``sv[0:3]`` the relative motion, ``sv[3:9]`` its covariance's Cholesky factor."""
    sv2 = rec.sigma_v * rec.sigma_v
    sw2 = rec.sigma_w * rec.sigma_w
    av2 = rec.alpha_v * rec.alpha_v
    aw2 = rec.alpha_w * rec.alpha_w
    avw2 = rec.alpha_vw * rec.alpha_vw
    x = 0.0
    y = 0.0
    th = 0.0
    dxx = 0.0
    dxy = 0.0
    dyy = 0.0
    s0 = 0.0
    sx = 0.0
    sy = 0.0
    sxx = 0.0
    syy = 0.0
    sxy = 0.0
    for k in range(ctrl.shape[0]):
        sdt = ctrl[k, 0]
        v = rec.scale_v * ctrl[k, 1]
        w = rec.scale_w * ctrl[k, 2]
        dd = v * sdt
        dth = w * sdt
        mid = th + 0.5 * dth
        half = 0.5 * dth
        chord = dd * (math.sin(half) / half) if abs(half) > 1e-9 else dd
        c = math.cos(mid)
        s = math.sin(mid)
        nx = x + chord * c
        ny = y + chord * s
        var_d = sv2 * sdt + av2 * abs(dd)
        var_w = sw2 * sdt + aw2 * abs(dth) + avw2 * abs(dd)
        spread = var_w * chord * chord / 12.0
        dxx += var_d * c * c + spread * s * s
        dxy += (var_d - spread) * c * s
        dyy += var_d * s * s + spread * c * c
        xm = 0.5 * (x + nx)
        ym = 0.5 * (y + ny)
        s0 += var_w
        sx += var_w * xm
        sy += var_w * ym
        sxx += var_w * xm * xm
        syy += var_w * ym * ym
        sxy += var_w * xm * ym
        x = nx
        y = ny
        th = th + dth
    c00 = dxx + syy - 2.0 * y * sy + y * y * s0
    c11 = dyy + sxx - 2.0 * x * sx + x * x * s0
    c01 = dxy + x * sy - sxy - x * y * s0 + y * sx
    c02 = sy - y * s0
    c12 = x * s0 - sx
    sv[0] = x
    sv[1] = y
    sv[2] = th
    _psd_cholesky(c00, c01, c02, c11, c12, s0, sv)


@kernel
def unicycle_sample(rec, sv, src, s0, dst, d0, m, U, Z):
    """``pose (+) (delta + L z)``. Rows: x, y, yaw, cos(yaw), sin(yaw)."""
    d_x = sv[0]
    d_y = sv[1]
    d_t = sv[2]
    l00 = sv[3]
    l10 = sv[4]
    l11 = sv[5]
    l20 = sv[6]
    l21 = sv[7]
    l22 = sv[8]
    sx = src[0, s0 : s0 + m]
    sy = src[1, s0 : s0 + m]
    st = src[2, s0 : s0 + m]
    sc = src[3, s0 : s0 + m]
    ss = src[4, s0 : s0 + m]
    px = dst[0, d0 : d0 + m]
    py = dst[1, d0 : d0 + m]
    pt = dst[2, d0 : d0 + m]
    pc = dst[3, d0 : d0 + m]
    ps = dst[4, d0 : d0 + m]
    z0 = Z[0]
    z1 = Z[1]
    z2 = Z[2]
    for j in range(m):
        a = d_x + l00 * z0[j]
        b = d_y + (l10 * z0[j] + l11 * z1[j])
        t = d_t + (l20 * z0[j] + l21 * z1[j] + l22 * z2[j])
        c = sc[j]
        s = ss[j]
        px[j] = sx[j] + c * a - s * b
        py[j] = sy[j] + s * a + c * b
        yaw = wrap_floor(st[j] + t)
        pt[j] = yaw
        sn, cs = vsincos(yaw)
        pc[j] = cs
        ps[j] = sn
