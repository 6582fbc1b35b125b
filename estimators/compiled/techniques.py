"""Kernels of the PF's robustness techniques on the compiled engine.

Recommended import: ``from estimators.compiled import techniques`` (used by
:mod:`estimators.compiled.step`).

Regularisation (:mod:`estimators.regularisation`, ``shrink`` off): after a resampling the
engine turns the covariance ``S`` of the cloud before resampling (the step's reported one)
into the kernel's root ``h D``, ``D`` the symmetric square root of ``S`` on the jittered
dimensions (:func:`kernel_root`, as :func:`estimators.regularisation.sqrt_psd`), and moves
each survivor by ``h D eps`` where it gathers them (:func:`jitter_chunk`): in the next step's
first pass, or at the end of a compiled call. The normals ``eps`` come from the chunk's own
stream, drawn before the chunk's motion draws, ``len(dims)`` per particle in particle order,
so a run is the same whether or not a compiled call ends between the resampling and the next
motion step, and with any number of threads.

Resetting's per-update test (:mod:`estimators.resetting`, ``reset=True``): after the first
pass of a step with measurement rows, :func:`reset_probe` draws ``probe`` templates from the
moved cloud by the prior weights, spreads their headings by ``heading_std``, moves each to a
pose consistent with one of the rows (the measurement record's ``invert`` kernel), and
compares ``log mean p(z | probe)`` with the cloud's ``log sum w p(z | x)`` (from the chunk
sums); :func:`reset_trigger` applies the per-step threshold and the averaged trigger
(``average_drop``) to that gap exactly as :meth:`estimators.resetting.Resetting._drifting`,
its averages kept in a small array. The draws come from the engine's extra stream. When
the test fires the kernel returns before the update, and the filter replaces particles and
finishes that step on the numpy path's code.

KLD-sampling (:mod:`estimators.kld`): at a resampling, :func:`kld_ancestors` draws the
ancestors i.i.d. from the weights until the bound of Fox's rule for the occupied pose bins is
met (a hash table of the bins, the draws from the extra stream) and the kernel returns; the
filter gathers the survivors into buffers of the new count (roughening them on the numpy
path's code when regularisation is on, since its bandwidth depends on the count).
"""

from __future__ import annotations

import math

import numpy as np

from estimators.compiled.dispatch import row_invert, row_loglik
from estimators.compiled.resample import bucket_search
from estimators.compiled.streams import draw_chunk
from estimators.compiled.streams import next_uniform as st_uniform
from models.kernels.common import kernel, wrap_floor
from models.kernels.vmath import vsincos

LOG_TINY = float(np.log(np.finfo(float).tiny))


@kernel
def kernel_root(cov, dims, h, root):
    """``root = h D`` with ``D D = S``, ``S`` the symmetrised ``cov[dims][:, dims]`` (negative
    eigenvalues as 0); ``False`` (and ``root`` untouched) if ``S`` is not finite."""
    k = dims.shape[0]
    s = np.empty((k, k))
    for i in range(k):
        for j in range(k):
            v = 0.5 * (cov[dims[i], dims[j]] + cov[dims[j], dims[i]])
            if not (v > -np.inf and v < np.inf):
                return False
            s[i, j] = v
    vals, vecs = np.linalg.eigh(s)
    for i in range(k):
        for j in range(k):
            acc = 0.0
            for q in range(k):
                lam = vals[q] if vals[q] > 0.0 else 0.0
                acc += vecs[i, q] * math.sqrt(lam) * vecs[j, q]
            root[i, j] = h * acc
    return True


@kernel
def jitter_chunk(G, g0, m, geo, dims, root, st):
    """Move the particles ``G[:, g0:g0 + m]`` by ``root^T eps`` on the rows ``dims`` (``eps``
    drawn from the stream ``st``), wrap the angles, and rewrite the yaw's cosine and sine rows
    if the yaw moved."""
    k = dims.shape[0]
    U = np.empty((0, m))
    E = np.empty((k, m))
    draw_chunk(st, m, U, E)
    for p in range(k):
        a = dims[p]
        ga = G[a, g0 : g0 + m]
        for j in range(m):
            acc = 0.0
            for q in range(k):
                acc += E[q, j] * root[q, p]
            ga[j] += acc
        if geo.is_angle[a]:
            for j in range(m):
                ga[j] = wrap_floor(ga[j])
        if a == geo.iyaw:
            gc = G[geo.icos, g0 : g0 + m]
            gs = G[geo.isin, g0 : g0 + m]
            for j in range(m):
                sn, cs = vsincos(ga[j])
                gs[j] = sn
                gc[j] = cs


@kernel
def regularise_resampled(cov, dims, h, root, rooted):
    """After a resampling: the kernel's root for the survivors' jitter (``rooted[0]`` = 1 if
    there is one to apply) and ``cov`` made the regularised density's, ``(1 + h^2) S`` on the
    jittered block (:meth:`estimators.regularisation.Regularisation.inflate`)."""
    rooted[0] = 1 if kernel_root(cov, dims, h, root) else 0
    f = 1.0 + h * h
    k = dims.shape[0]
    for i in range(k):
        for j in range(k):
            cov[dims[i], dims[j]] *= f


@kernel
def reset_trigger(gap, threshold, average_drop, alpha_fast, alpha_slow, avg):
    """Whether the probe's advantage ``gap`` (nats) resets the cloud: above ``threshold``, or
    the averaged trigger (``average_drop > 0``) of
    :meth:`estimators.resetting.Resetting._drifting`, with ``avg`` = (short-term average,
    long-term average, count of gaps in them) updated in place."""
    if gap > threshold:
        avg[0] = avg[1]
        return True
    if average_drop <= 0.0 or not (gap > -np.inf and gap < np.inf):
        return False
    avg[2] += 1.0
    count = avg[2]
    if count == 1.0:
        avg[0] = gap
        avg[1] = gap
        return False
    fast = avg[0] + max(alpha_fast, 1.0 / count) * (gap - avg[0])
    slow = avg[1] + max(alpha_slow, 1.0 / count) * (gap - avg[1])
    if fast - slow > average_drop:
        avg[0] = avg[1]
        return True
    avg[0] = fast
    avg[1] = slow
    return False


@kernel
def reset_probe(lrec, qrec, geo, cfg, rows, P, lw, uniform_lw, lw_off, cloud_fit, st, cum, T):
    """The probe's advantage ``log mean p(rows | probe) - cloud_fit`` (nats): ``probe``
    templates drawn from the particles ``P`` by the prior weights (``lw``, normalised as the
    engine keeps them), headings spread by ``heading_std``, each inverted from one of the
    rows (chosen at random) into the probe states ``T`` (``(d + 2, probe)``). Draws from the
    stream ``st``; ``cum`` is ``(N,)`` scratch."""
    n = P.shape[1]
    rows_n = P.shape[0]
    probe = T.shape[1]
    k_rows = rows.shape[0]
    U = np.empty((2, probe))
    Z = np.empty((3, probe))
    draw_chunk(st, probe, U, Z)
    if not uniform_lw:
        acc = 0.0
        for i in range(n):
            v = lw[i] - lw_off
            acc += math.exp(v if v > LOG_TINY else LOG_TINY)
            cum[i] = acc
    for j in range(probe):
        u = U[0, j]
        if uniform_lw:
            src = min(int(u * n), n - 1)
        else:
            target = u * cum[n - 1]
            lo = 0
            hi = n
            while lo < hi:
                mid = (lo + hi) >> 1
                if cum[mid] <= target:
                    lo = mid + 1
                else:
                    hi = mid
            src = min(lo, n - 1)
        for r in range(rows_n):
            T[r, j] = P[r, src]
        if cfg.heading_std > 0.0:
            yaw = wrap_floor(T[geo.iyaw, j] + cfg.heading_std * Z[0, j])
            T[geo.iyaw, j] = yaw
            sn, cs = vsincos(yaw)
            T[geo.isin, j] = sn
            T[geo.icos, j] = cs
        ri = min(int(U[1, j] * k_rows), k_rows - 1) if k_rows > 1 else 0
        row_invert(qrec, rows[ri], T, j, Z[1, j], Z[2, j])
    ll = np.zeros(probe)
    tmp = np.empty(probe)
    for r in range(k_rows):
        row_loglik(lrec, qrec, rows[r], T, 0, probe, tmp)
        for j in range(probe):
            ll[j] += tmp[j]
    m = -np.inf
    for j in range(probe):
        if ll[j] > m:
            m = ll[j]
    if not (m > -np.inf and m < np.inf):
        return m - cloud_fit
    s = 0.0
    for j in range(probe):
        if ll[j] > -np.inf:
            s += math.exp(ll[j] - m)
    return m + math.log(s) - math.log(probe) - cloud_fit


@kernel
def kld_bound(k, epsilon, z):
    """:func:`estimators.kld.kld_bound` with ``z`` the ``1 - delta`` normal quantile."""
    if k <= 1:
        return 1
    a = 2.0 / (9.0 * (k - 1))
    b = 1.0 - a + math.sqrt(a) * z
    return int(math.ceil((k - 1) / (2.0 * epsilon) * b * b * b))  # noqa: RUF046 (numba)


@kernel
def kld_ancestors(P, geo, cfg, gc, tab, st, anc, keys, used):
    """KLD-sampling's ancestors (:meth:`estimators.kld.KLDSampling.resample`): multinomial
    draws from the global cumulative weights ``gc`` (bucket table ``tab``; uniforms from the
    stream ``st``) in batches of ``kld_batch``, each ancestor's pose binned on the
    ``kld_bins`` grid, until the count reaches ``max(kld_min, n(k))`` for the ``k`` occupied
    bins or ``kld_max``. ``keys`` ``(H, 3)`` and ``used`` ``(H,)`` are an open-addressing
    table of the occupied bins (``H`` a power of two above ``kld_max``). Returns the count;
    the ancestors are ``anc[:count]``."""
    n = P.shape[1]
    h = used.shape[0]
    mask = h - 1
    for i in range(h):
        used[i] = 0
    occupied = 0
    count = 0
    n_max = cfg.kld_max
    while count < n_max:
        stop = min(count + cfg.kld_batch, n_max)
        for j in range(count, stop):
            a = bucket_search(gc, tab, n, st_uniform(st))
            anc[j] = a
            bx = np.int64(math.floor(P[geo.ix, a] / cfg.kld_bins[0]))
            by = np.int64(math.floor(P[geo.iy, a] / cfg.kld_bins[1]))
            bz = np.int64(math.floor(P[geo.iyaw, a] / cfg.kld_bins[2]))
            slot = (bx * 73856093 ^ by * 19349663 ^ bz * 83492791) & mask
            while used[slot] and not (
                keys[slot, 0] == bx and keys[slot, 1] == by and keys[slot, 2] == bz
            ):
                slot = (slot + 1) & mask
            if not used[slot]:
                used[slot] = 1
                keys[slot, 0] = bx
                keys[slot, 1] = by
                keys[slot, 2] = bz
                occupied += 1
        count = stop
        if count >= max(cfg.kld_min, kld_bound(occupied, cfg.kld_epsilon, cfg.kld_z)):
            break
    return count
