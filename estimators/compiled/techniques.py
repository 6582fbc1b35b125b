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
"""

from __future__ import annotations

import math

import numpy as np

from estimators.compiled.streams import draw_chunk
from models.kernels.common import kernel, wrap_floor
from models.kernels.vmath import vsincos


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
