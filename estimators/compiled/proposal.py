"""The linearised optimal proposal (:mod:`estimators.proposal`) on the compiled engine.

Recommended import: ``from estimators.compiled import proposal`` (used by
:mod:`estimators.compiled.step`).

Per step, serially, :func:`step_noise` asks the motion record for the step's noise covariance
``Q`` (its ``noise`` kernel, :mod:`models.kernels.table`) and factors it; a step whose ``Q`` is
not positive definite, or without measurement rows, is a bootstrap step, as on the numpy path.
Per chunk, :func:`propose` is :meth:`estimators.proposal.LinearisedProposal.propose` for the
chunk's ``m`` particles, each loop running over the particles (structure of arrays, so LLVM
vectorises it): the motion record's ``mean`` kernel gives ``f``, the measurement record's
``residual`` kernel ``r`` at ``f`` and, for the Jacobian, at ``f`` moved by ``fd_step`` along
each state dimension (the yaw's cos/sin rows recomputed), a forward difference as the numpy
path's; then ``S = J Q J^T + R`` (the rows' ``noise`` blocks), ``X = S^-1 J Q`` (Cholesky),
``mu = f - X^T r(f)``, ``P = Q - X^T J Q`` (symmetrised, plus ``1e-12 I``), its Cholesky factor
``L``, the draw ``x = mu + L eps`` (angles wrapped) and the correction
``log N(x; f, Q) - log N(x; mu, P)``. The normals ``eps`` are the first ``d`` of each
particle's normals in the chunk's stream (what a ``(N, d)`` ``standard_normal`` request of
the numpy path gets when fed the same draws). A particle whose ``S`` or ``P`` is not positive
definite, or whose correction is not finite, is drawn from ``N(f, Q)`` instead
(``x = f + chol(Q) eps``, correction 0), as the numpy path does.

A record without these kernels gets a no-op (:func:`propose` and :func:`step_noise` return
``False``): the filter never asks for the proposal with such models
(:func:`estimators.compiled.filter.proposal_kernel`).
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import overload

from estimators.compiled.dispatch import _entry
from models.kernels.common import kernel, wrap_floor
from models.kernels.vmath import vsincos

LOG_2PI = math.log(2.0 * math.pi)


def has_proposal(motion: object, measurement: object) -> bool:
    """Whether the two records have the proposal's kernels (:mod:`models.kernels.table`)."""
    from models.kernels import table

    me = table.MOTION.get(type(motion))
    qe = table.MEASUREMENT.get(type(measurement))
    return (
        me is not None
        and qe is not None
        and me.mean is not None
        and me.noise is not None
        and qe.residual is not None
        and qe.noise is not None
        and qe.res_dim > 0
    )


@kernel
def cholesky_small(q, out):
    """``out`` = the lower Cholesky factor of ``q``; ``False`` if ``q`` is not positive
    definite (a pivot not above 0, or not finite)."""
    d = q.shape[0]
    for i in range(d):
        for k in range(d):
            out[i, k] = 0.0
    for i in range(d):
        for k in range(i + 1):
            s = q[i, k]
            for p in range(k):
                s -= out[i, p] * out[k, p]
            if i == k:
                if not (s > 0.0 and s < np.inf):
                    return False
                out[i, i] = math.sqrt(s)
            else:
                out[i, k] = s / out[k, k]
    return True


def step_noise(mrec, sv, q, qchol):
    """The step's ``Q`` into ``q`` and its Cholesky factor into ``qchol``; whether the step
    can take the proposal (``Q`` positive definite)."""
    raise NotImplementedError("called from compiled code only")


@overload(step_noise)
def _step_noise(mrec, sv, q, qchol):
    fn = _entry("motion", mrec).noise
    if fn is None:

        def none(mrec, sv, q, qchol):
            return False

        return none

    def impl(mrec, sv, q, qchol):
        fn(mrec, sv, q)
        return cholesky_small(q, qchol)

    return impl


#: Particles per block of the proposal's algebra: its working arrays, ``(.., BLOCK)`` each,
#: stay in the core's caches (a chunk-wide structure of arrays does not).
BLOCK = 256


@kernel
def chol_soa(A, L, bad, m, s):
    """Per particle ``j < m``, ``L[:, :, j]`` = the lower Cholesky factor of ``A[:, :, j]``;
    ``bad[j] = 1`` where ``A`` is not positive definite (its factor then garbage). ``s`` is
    scratch of at least ``m``."""
    n = A.shape[0]
    for i in range(n):
        for k in range(i + 1):
            for j in range(m):
                s[j] = A[i, k, j]
            for p in range(k):
                lip = L[i, p]
                lkp = L[k, p]
                for j in range(m):
                    s[j] -= lip[j] * lkp[j]
            lik = L[i, k]
            if i == k:
                for j in range(m):
                    v = s[j]
                    ok = v > 0.0 and v < np.inf
                    bad[j] |= 0 if ok else 1
                    lik[j] = math.sqrt(v if ok else 1.0)
            else:
                lkk = L[k, k]
                for j in range(m):
                    lik[j] = s[j] / lkk[j]


@kernel
def propose_core(geo, q, qchol, m, F, r0, J, act, R, Z, X, corr, bad, JQ, S, LS, W, C, LP, V, D3):
    """The proposal's algebra for ``m`` particles (module docstring): ``F`` ``(d + 2, B)``
    the means, ``r0`` ``(M, B)`` the residuals at them, ``J`` ``(M, d, B)`` the Jacobians, ``R``
    ``(M, M)``, ``Z`` the normals ``eps`` ``(d, B)``. Writes the draws into ``X`` ``(d + 2, B)``
    (with the yaw's cos/sin rows) and the corrections into ``corr``; ``bad`` ``(B,)`` starts
    at 0. ``act[a]`` is 0 where the Jacobian's column ``a`` is 0 for every particle (a state
    dimension the rows do not see): the terms it would add are exact zeros and are skipped.
    ``JQ`` .. ``LP`` are working arrays of the shapes their names say, ``V`` ``(6, B)`` and
    ``D3`` ``(3, d, B)`` more of them."""
    d = geo.d
    big_m = r0.shape[0]
    # The columns of JQ that can be non-zero (W's too, as W = S^-1 JQ).
    kact = np.zeros(d, dtype=np.int64)
    for a in range(d):
        for b in range(d):
            if act[b] and q[b, a] != 0.0:
                kact[a] = 1
    for i in range(big_m):
        for a in range(d):
            if not kact[a]:
                continue
            o = JQ[i, a]
            for j in range(m):
                o[j] = 0.0
            for b in range(d):
                qba = q[b, a]
                if act[b] and qba != 0.0:
                    jb = J[i, b]
                    for j in range(m):
                        o[j] += jb[j] * qba
    for i in range(big_m):
        for k in range(i + 1):
            o = S[i, k]
            rik = R[i, k]
            for j in range(m):
                o[j] = rik
            for a in range(d):
                if not (act[a] and kact[a]):
                    continue
                ja = JQ[i, a]
                jk = J[k, a]
                for j in range(m):
                    o[j] += ja[j] * jk[j]
    chol_soa(S, LS, bad, m, V[0])
    # W = S^-1 JQ, column by column: forward then backward substitution.
    for a in range(d):
        if not kact[a]:
            continue
        for i in range(big_m):
            wi = W[i, a]
            ji = JQ[i, a]
            for j in range(m):
                wi[j] = ji[j]
            for p in range(i):
                lip = LS[i, p]
                wp = W[p, a]
                for j in range(m):
                    wi[j] -= lip[j] * wp[j]
            lii = LS[i, i]
            for j in range(m):
                wi[j] = wi[j] / lii[j]
        for i in range(big_m - 1, -1, -1):
            wi = W[i, a]
            for p in range(i + 1, big_m):
                lpi = LS[p, i]
                wp = W[p, a]
                for j in range(m):
                    wi[j] -= lpi[j] * wp[j]
            lii = LS[i, i]
            for j in range(m):
                wi[j] = wi[j] / lii[j]
    # mu = f - W^T r0 (into X's state rows, then the draw is added).
    for a in range(d):
        xa = X[a]
        fa = F[a]
        for j in range(m):
            xa[j] = fa[j]
        if not kact[a]:
            continue
        for i in range(big_m):
            wi = W[i, a]
            ri = r0[i]
            for j in range(m):
                xa[j] -= wi[j] * ri[j]
    mu = D3[0]
    for a in range(d):
        mu[a, :] = X[a, :]
    # P = Q - W^T JQ (symmetric: the lower triangle), plus 1e-12 I.
    for a in range(d):
        for b in range(a + 1):
            o = C[a, b]
            v0 = 0.5 * (q[a, b] + q[b, a]) + (1e-12 if a == b else 0.0)
            for j in range(m):
                o[j] = v0
            if not (kact[a] and kact[b]):
                continue
            for i in range(big_m):
                wa = W[i, a]
                jb = JQ[i, b]
                for j in range(m):
                    o[j] -= wa[j] * jb[j]
    chol_soa(C, LP, bad, m, V[0])
    # The draw x = mu + L eps, and its two log-densities (residuals to f and to mu, angles
    # wrapped, through the two factors).
    for a in range(d):
        xa = X[a]
        for b in range(a + 1):
            lab = LP[a, b]
            zb = Z[b]
            for j in range(m):
                xa[j] += lab[j] * zb[j]
        if geo.is_angle[a]:
            for j in range(m):
                xa[j] = wrap_floor(xa[j])
    lq = V[1]
    lp = V[2]
    det_p = V[3]
    for j in range(m):
        lq[j] = 0.0
        lp[j] = 0.0
        det_p[j] = 1.0
    sol_q = D3[1]
    sol_p = D3[2]
    for a in range(d):
        xa = X[a]
        fa = F[a]
        ma = mu[a]
        sq = sol_q[a]
        sp = sol_p[a]
        if geo.is_angle[a]:
            for j in range(m):
                sq[j] = wrap_floor(xa[j] - fa[j])
                sp[j] = wrap_floor(xa[j] - ma[j])
        else:
            for j in range(m):
                sq[j] = xa[j] - fa[j]
                sp[j] = xa[j] - ma[j]
        for b in range(a):
            qab = qchol[a, b]
            if qab != 0.0:
                sb = sol_q[b]
                for j in range(m):
                    sq[j] -= qab * sb[j]
            lab = LP[a, b]
            pb = sol_p[b]
            for j in range(m):
                sp[j] -= lab[j] * pb[j]
        inv_qaa = 1.0 / qchol[a, a]
        laa = LP[a, a]
        for j in range(m):
            u = sq[j] * inv_qaa
            lq[j] += u * u
            t = sp[j] / laa[j]
            sp[j] = t
            lp[j] += t * t
            det_p[j] *= laa[j]
    log_det_q = 0.0
    for a in range(d):
        log_det_q += math.log(qchol[a, a])
    nbad = 0
    for j in range(m):
        # log N(x; f, Q) - log N(x; mu, P): the 2 pi terms cancel.
        c = -0.5 * lq[j] - log_det_q + 0.5 * lp[j] + math.log(det_p[j])
        ok = bad[j] == 0 and c > -np.inf and c < np.inf
        corr[j] = c if ok else 0.0
        bad[j] = 0 if ok else 1
        nbad += bad[j]
    if nbad > 0:
        # The particles without a proposal: x = f + chol(Q) eps.
        for j in range(m):
            if bad[j]:
                for a in range(d):
                    v = F[a, j]
                    for b in range(a + 1):
                        v += qchol[a, b] * Z[b, j]
                    X[a, j] = wrap_floor(v) if geo.is_angle[a] else v
    xyaw = X[geo.iyaw]
    xc = X[geo.icos]
    xs = X[geo.isin]
    for j in range(m):
        sn, cs = vsincos(xyaw[j])
        xs[j] = sn
        xc[j] = cs


def propose(mrec, qrec, geo, sv, q, qchol, rows, src, s0, P, lo, m, Z, fd_step, corr):
    """The proposal's draws of ``m`` particles ``src[:, s0:s0 + m]`` into ``P[:, lo:lo + m]``
    and their weight corrections into ``corr[lo:lo + m]`` (module docstring)."""
    raise NotImplementedError("called from compiled code only")


@overload(propose)
def _propose(mrec, qrec, geo, sv, q, qchol, rows, src, s0, P, lo, m, Z, fd_step, corr):
    me = _entry("motion", mrec)
    qe = _entry("measurement", qrec)
    mean = me.mean
    residual = qe.residual
    noise = qe.noise
    dim = qe.res_dim
    if mean is None or residual is None or noise is None:

        def none(mrec, qrec, geo, sv, q, qchol, rows, src, s0, P, lo, m, Z, fd_step, corr):
            return None

        return none

    def impl(mrec, qrec, geo, sv, q, qchol, rows, src, s0, P, lo, m, Z, fd_step, corr):
        d = geo.d
        k_rows = rows.shape[0]
        big_m = dim * k_rows
        rn = d + 2
        B = BLOCK
        F = np.empty((rn, B))
        Fs = np.empty((rn, B))
        X = np.empty((rn, B))
        r0 = np.empty((big_m, B))
        rk = np.empty((big_m, B))
        J = np.empty((big_m, d, B))
        JQ = np.empty((big_m, d, B))
        W = np.empty((big_m, d, B))
        S = np.empty((big_m, big_m, B))
        LS = np.empty((big_m, big_m, B))
        C = np.empty((d, d, B))
        LP = np.empty((d, d, B))
        V = np.empty((6, B))
        D3 = np.empty((3, d, B))
        Zb = np.empty((d, B))
        bad = np.empty(B, dtype=np.int64)
        act = np.empty(d, dtype=np.int64)
        R = np.zeros((big_m, big_m))
        for r in range(k_rows):
            noise(qrec, rows[r], R, r * dim)
        for b0 in range(0, m, B):
            mb = min(B, m - b0)
            mean(mrec, sv, src, s0 + b0, F, 0, mb)
            for r in range(k_rows):
                residual(qrec, rows[r], F, 0, mb, r0, r * dim)
            for row in range(rn):
                fr = F[row]
                gr = Fs[row]
                for j in range(mb):
                    gr[j] = fr[j]
            for k in range(d):
                # f moved along dimension k (the rows moved back after it).
                fk = Fs[k]
                f0 = F[k]
                for j in range(mb):
                    fk[j] = f0[j] + fd_step
                if k == geo.iyaw:
                    fc = Fs[geo.icos]
                    fs = Fs[geo.isin]
                    for j in range(mb):
                        sn, cs = vsincos(fk[j])
                        fs[j] = sn
                        fc[j] = cs
                for r in range(k_rows):
                    residual(qrec, rows[r], Fs, 0, mb, rk, r * dim)
                for j in range(mb):
                    fk[j] = f0[j]
                if k == geo.iyaw:
                    for row in (geo.icos, geo.isin):
                        fr = F[row]
                        gr = Fs[row]
                        for j in range(mb):
                            gr[j] = fr[j]
                nz = 0
                for i in range(big_m):
                    ji = J[i, k]
                    ri = rk[i]
                    r0i = r0[i]
                    for j in range(mb):
                        v = (ri[j] - r0i[j]) / fd_step
                        ji[j] = v
                        nz += 1 if v != 0.0 else 0
                act[k] = 1 if nz > 0 else 0
            for a in range(d):
                za = Zb[a]
                for j in range(mb):
                    za[j] = Z[a, b0 + j]
            for j in range(mb):
                bad[j] = 0
            cb = corr[lo + b0 : lo + b0 + mb]
            propose_core(
                geo, q, qchol, mb, F, r0, J, act, R, Zb, X, cb, bad, JQ, S, LS, W, C, LP, V, D3
            )
            for row in range(rn):
                xr = X[row]
                pr = P[row, lo + b0 : lo + b0 + mb]
                for j in range(mb):
                    pr[j] = xr[j]

    return impl
