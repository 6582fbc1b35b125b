"""Kernels of the seed's motion (eq. 1-2) and the two pylon measurement models.

Recommended import: ``from models.kernels import seed`` (numba; imported by the engine).

Each function works on ``m`` particles of a chunk: state rows read from ``src[:, s0:s0+m]``
and written to ``dst[:, d0:d0+m]`` (the two may be the same memory: every element is read
before it is written); the draws are ``U[k, j]`` (uniforms in ``[0, 1)``) and ``Z[k, j]``
(standard normals) of particle ``j``. They mirror :meth:`models.motion.SeedMotion.sample`,
:meth:`models.measurement.SeedPylonMeasurement.log_likelihood` and
:meth:`models.measurement.LidarFrameMeasurement.log_likelihood`.
"""

from __future__ import annotations

from models.kernels.common import kernel, wrap_floor
from models.kernels.vmath import vsincos

#: Draws per particle of the seed motion: the speed's uniform, the compass noise.
SEED_UNIFORMS, SEED_NORMALS = 1, 1
#: Rows of ``src`` that :func:`seed_sample` reads: x, y, cos and sin of the yaw (the new yaw is
#: the compass's, so the old one is never read).
SEED_READS = (0, 1, 3, 4)


@kernel
def seed_prepare(rec, ctrl, dt, sv):
    """Per step: the compass yaw ``ctrl[0, 0]`` and ``dt``."""
    sv[0] = ctrl[0, 0]
    sv[1] = dt


@kernel
def seed_sample(rec, sv, src, s0, dst, d0, m, U, Z):
    """Eq. (1)-(2): move along the previous yaw at ``U(0, vmax)``, yaw = compass + noise.
    Rows: x, y, yaw, cos(yaw), sin(yaw)."""
    yaw_c = sv[0]
    dt = sv[1]
    vmax = rec.vmax
    sig = rec.sigma_yaw
    sx = src[0, s0 : s0 + m]
    sy = src[1, s0 : s0 + m]
    sc = src[3, s0 : s0 + m]
    ss = src[4, s0 : s0 + m]
    px = dst[0, d0 : d0 + m]
    py = dst[1, d0 : d0 + m]
    pt = dst[2, d0 : d0 + m]
    pc = dst[3, d0 : d0 + m]
    ps = dst[4, d0 : d0 + m]
    u = U[0]
    z = Z[0]
    for j in range(m):
        speed = vmax * u[j]
        px[j] = sx[j] + speed * sc[j] * dt
        py[j] = sy[j] + speed * ss[j] * dt
    for j in range(m):
        yaw = wrap_floor(yaw_c + sig * z[j])
        pt[j] = yaw
        s, c = vsincos(yaw)
        pc[j] = c
        ps[j] = s


@kernel
def pylon_d2(rec, row, P, lo, m, out):
    """Squared Mahalanobis distance of one ``[lx, ly]`` lidar row, per particle."""
    lx = row[0]
    ly = row[1]
    px = P[rec.ix, lo : lo + m]
    py = P[rec.iy, lo : lo + m]
    pc = P[rec.icos, lo : lo + m]
    ps = P[rec.isin, lo : lo + m]
    inv_var = 1.0 / (rec.sigma * rec.sigma)
    mx = rec.lm_x
    my = rec.lm_y
    if rec.lidar_frame == 0:
        # eq. (3)-(4): the reading rotated into the global frame against landmark - position.
        for j in range(m):
            rx = (lx * ps[j] + ly * pc[j]) - (mx - px[j])
            ry = (-lx * pc[j] + ly * ps[j]) - (my - py[j])
            out[j] = (rx * rx + ry * ry) * inv_var
    else:
        # The reading against h(x) = global_to_lidar(landmark - position, yaw).
        for j in range(m):
            dx = mx - px[j]
            dy = my - py[j]
            rx = lx - (ps[j] * dx - pc[j] * dy)
            ry = ly - (pc[j] * dx + ps[j] * dy)
            out[j] = (rx * rx + ry * ry) * inv_var


#: Components of one pylon row's residual.
PYLON_RESIDUAL_DIM = 2


@kernel
def pylon_residual(rec, row, P, lo, m, out, o0):
    """The row's residual ``observed - predict`` per particle into ``out[o0:o0 + 2]`` (what
    :func:`pylon_d2` squares; the models' ``residual(observed(row, x), predict(x, row))``)."""
    lx = row[0]
    ly = row[1]
    px = P[rec.ix, lo : lo + m]
    py = P[rec.iy, lo : lo + m]
    pc = P[rec.icos, lo : lo + m]
    ps = P[rec.isin, lo : lo + m]
    ox = out[o0]
    oy = out[o0 + 1]
    mx = rec.lm_x
    my = rec.lm_y
    if rec.lidar_frame == 0:
        for j in range(m):
            ox[j] = (lx * ps[j] + ly * pc[j]) - (mx - px[j])
            oy[j] = (-lx * pc[j] + ly * ps[j]) - (my - py[j])
    else:
        for j in range(m):
            dx = mx - px[j]
            dy = my - py[j]
            ox[j] = lx - (ps[j] * dx - pc[j] * dy)
            oy[j] = ly - (pc[j] * dx + ps[j] * dy)


@kernel
def pylon_noise(rec, row, R, o0):
    """The row's noise covariance ``sigma^2 I`` into the block ``R[o0:o0 + 2, o0:o0 + 2]``."""
    v = rec.sigma * rec.sigma
    R[o0, o0] = v
    R[o0 + 1, o0 + 1] = v
    R[o0, o0 + 1] = 0.0
    R[o0 + 1, o0] = 0.0


@kernel
def pylon_loglik(rec, row, P, lo, m, out):
    """``log N(row; h(x), sigma^2 I)`` per particle."""
    pylon_d2(rec, row, P, lo, m, out)
    norm = rec.log_norm
    for j in range(m):
        out[j] = norm - 0.5 * out[j]


@kernel
def pylon_invert(rec, row, T, j, e0, e1):
    """Resetting's draw (:meth:`models.measurement.SeedPylonMeasurement.invert`): state ``j``
    of ``T`` put at ``landmark - R(yaw) reading`` with the reading's noise ``sigma (e0, e1)``
    (in the lidar frame for the lidar-frame model, else in the global frame), given its yaw
    (its cosine and sine rows)."""
    c = T[rec.icos, j]
    s = T[rec.isin, j]
    lx = row[0]
    ly = row[1]
    if rec.lidar_frame:
        lx += rec.sigma * e0
        ly += rec.sigma * e1
    ox = lx * s + ly * c
    oy = -lx * c + ly * s
    if not rec.lidar_frame:
        ox += rec.sigma * e0
        oy += rec.sigma * e1
    T[rec.ix, j] = rec.lm_x - ox
    T[rec.iy, j] = rec.lm_y - oy
