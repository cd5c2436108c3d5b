"""numba versions of `quadfdd.monitoring.kernels` (imported only when numba is installed).

Module-level functions so that ``cache=True`` keeps the compiled code between processes. The
parallel kernel splits the rows into blocks of `BLOCK`; a block is scaled into a transposed buffer
(variables × rows) so that every inner loop runs along the rows, which the compiler vectorises
without reordering any sum (no fastmath): the numbers differ from the numpy reference only by the
order of the terms inside the dot products.
"""

from __future__ import annotations

import numba
import numpy as np

BLOCK = 256


@numba.njit(cache=True, nogil=True)
def _block(x, i0, i1, mean, inv_scale, loadings, inv_eigenvalues, has_residual, rbc_weight_t2,
           rbc_weight_spe, zt, tt, e, ct, t2, spe, rbc_t2, rbc_spe):
    """Statistics (when `t2` is not empty) and RBC (when `rbc_*` are not empty) of rows i0:i1."""
    m, a = loadings.shape
    nb = i1 - i0
    for i in range(nb):
        for j in range(m):
            zt[j, i] = (x[i0 + i, j] - mean[j]) * inv_scale[j]
    for k in range(a):
        for i in range(nb):
            tt[k, i] = 0.0
    for j in range(m):
        for k in range(a):
            p = loadings[j, k]
            for i in range(nb):
                tt[k, i] += zt[j, i] * p
    if t2.size:
        for i in range(nb):
            t2[i0 + i] = 0.0
            spe[i0 + i] = 0.0
        for k in range(a):
            w = inv_eigenvalues[k]
            for i in range(nb):
                t2[i0 + i] += tt[k, i] * tt[k, i] * w
    if (t2.size and has_residual) or rbc_spe.size:
        for j in range(m):
            for i in range(nb):
                e[i] = zt[j, i]
            for k in range(a):
                p = loadings[j, k]
                for i in range(nb):
                    e[i] -= tt[k, i] * p
            if t2.size and has_residual:
                for i in range(nb):
                    spe[i0 + i] += e[i] * e[i]
            if rbc_spe.size:
                w = rbc_weight_spe[j]
                for i in range(nb):
                    ct[j, i] = e[i] * e[i] * w
        if rbc_spe.size:
            _store(ct, rbc_spe, i0, nb)
    if rbc_t2.size:
        for k in range(a):
            w = inv_eigenvalues[k]
            for i in range(nb):
                tt[k, i] *= w
        for j in range(m):
            for i in range(nb):
                e[i] = 0.0
            for k in range(a):
                p = loadings[j, k]
                for i in range(nb):
                    e[i] += tt[k, i] * p
            w = rbc_weight_t2[j]
            for i in range(nb):
                ct[j, i] = e[i] * e[i] * w
        _store(ct, rbc_t2, i0, nb)


@numba.njit(cache=True, nogil=True)
def _store(ct, out, i0, nb):
    """Rows i0:i0+nb of `out` from the transposed buffer `ct` (writes along the output's rows)."""
    m = ct.shape[0]
    for i in range(nb):
        for j in range(m):
            out[i0 + i, j] = ct[j, i]


@numba.njit(cache=True, parallel=True, nogil=True)
def _fused(x, mean, inv_scale, loadings, inv_eigenvalues, has_residual, rbc_weight_t2, rbc_weight_spe,
           t2, spe, rbc_t2, rbc_spe):
    n, m = x.shape
    a = loadings.shape[1]
    for b in numba.prange((n + BLOCK - 1) // BLOCK):
        zt, tt, e, ct = np.empty((m, BLOCK)), np.empty((a, BLOCK)), np.empty(BLOCK), np.empty((m, BLOCK))
        _block(x, b * BLOCK, min(n, (b + 1) * BLOCK), mean, inv_scale, loadings, inv_eigenvalues, has_residual,
               rbc_weight_t2, rbc_weight_spe, zt, tt, e, ct, t2, spe, rbc_t2, rbc_spe)


def fused(x, mean, inv_scale, loadings_t, inv_eigenvalues, has_residual, statistics, rbc_weight_t2,
          rbc_weight_spe):
    """(t2, spe, rbc_t2, rbc_spe): each None unless asked for (`statistics`; a weight not None)."""
    n, m = x.shape
    empty1, empty2 = np.empty(0), np.empty((0, m))
    t2, spe = (np.empty(n), np.empty(n)) if statistics else (empty1, empty1)
    c_t2 = np.empty((n, m)) if rbc_weight_t2 is not None else empty2
    c_spe = np.empty((n, m)) if rbc_weight_spe is not None else empty2
    _fused(x, mean, inv_scale, np.ascontiguousarray(loadings_t.T), inv_eigenvalues, bool(has_residual),
           empty1 if rbc_weight_t2 is None else rbc_weight_t2, empty1 if rbc_weight_spe is None else rbc_weight_spe,
           t2, spe, c_t2, c_spe)
    return (t2 if statistics else None, spe if statistics else None,
            c_t2 if rbc_weight_t2 is not None else None, c_spe if rbc_weight_spe is not None else None)


@numba.njit(cache=True, nogil=True)
def score_one(x, mean, inv_scale, loadings, inv_eigenvalues, has_residual):
    """T² and SPE of one raw sample; `loadings` is P, (m, A)."""
    m, a = loadings.shape
    z, t = np.empty(m), np.zeros(a)
    for j in range(m):
        z[j] = (x[j] - mean[j]) * inv_scale[j]
        for k in range(a):
            t[k] += z[j] * loadings[j, k]
    t2 = 0.0
    for k in range(a):
        t2 += t[k] * t[k] * inv_eigenvalues[k]
    spe = 0.0
    if has_residual:
        for j in range(m):
            r = z[j]
            for k in range(a):
                r -= t[k] * loadings[j, k]
            spe += r * r
    return t2, spe


@numba.njit(cache=True, nogil=True)
def stacked_statistics(m_, w, pt, p, l_, e_):
    """As `kernels.stacked_statistics_numpy`, in one compiled call."""
    n_z, n_t, n_s = m_.shape[0], pt.shape[0], l_.shape[0]
    z = np.zeros(n_z)
    for i in range(n_z):
        s = 0.0
        for j in range(w.shape[0]):
            s += m_[i, j] * w[j]
        z[i] = s
    t = np.zeros(n_t)
    for k in range(n_t):
        s = 0.0
        for i in range(n_z):
            s += pt[k, i] * z[i]
        t[k] = s
    t2, spe = np.zeros(n_s), np.zeros(n_s)
    for g in range(n_s):
        s = 0.0
        for k in range(n_t):
            s += l_[g, k] * t[k] * t[k]
        t2[g] = s
    for i in range(n_z):
        r = z[i]
        for k in range(n_t):
            r -= p[i, k] * t[k]
        for g in range(n_s):
            spe[g] += e_[g, i] * r * r
    return t2, spe
