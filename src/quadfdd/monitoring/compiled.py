"""numba versions of `quadfdd.monitoring.kernels` (imported only when numba is installed).

Module-level functions so that ``cache=True`` keeps the compiled code between processes. The batch
kernel reads each raw row once and keeps it in registers: scale it, project it onto the loadings four
components at a time (one accumulator each, the loadings padded with zero rows to a multiple of four,
which adds exact zeros), reconstruct, square and sum; rows run in parallel over blocks of `BLOCK`. The
sums may be reassociated and multiply-adds fused (``fastmath`` reassoc and contract only, so NaN and
inf still propagate to the outputs, where the caller looks for them): the numbers differ from the
numpy reference by rounding only (tested to 1e-12). With orthonormal loadings (a PCA's) and T² + SPE
alone, up to four components take one pass per row and no stored residual: SPE = ‖z‖² − ‖t‖², the
residual itself where that difference would lose digits (`_rows4_orthonormal`).
"""

from __future__ import annotations

import numba
import numpy as np

BLOCK = 2048  # rows per parallel task
#: the one-pass SPE (‖z‖² − ‖t‖²) is kept when it is at least this share of ‖z‖²: its rounding error is
#: then within ~1e-13 of the SPE; below it, the row's residual is computed (e.g. a sample on the model plane)
CANCELLATION = 1e-2
_FAST = {"reassoc", "contract"}  # no nnan / ninf: a non-finite sample must give non-finite outputs


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
def _rows(x, i0, i1, mean, inv_scale, pt, inv_eigenvalues, has_residual, rbc_weight_t2, rbc_weight_spe,
          z, r, t, t2, spe, rbc_t2, rbc_spe):
    """Statistics (when `t2` is not empty) and RBC (when `rbc_*` are not empty) of rows i0:i1; `pt`
    holds the loadings as rows, a multiple of four of them; `z`, `r` (m,) and `t` (a,) are scratch."""
    m = x.shape[1]
    a = pt.shape[0]
    statistics, want_t2, want_spe = t2.size > 0, rbc_t2.size > 0, rbc_spe.size > 0
    residual = (statistics and has_residual) or want_spe
    for i in range(i0, i1):
        for j in range(m):
            z[j] = (x[i, j] - mean[j]) * inv_scale[j]
        for g in range(0, a, 4):
            p0, p1, p2, p3 = pt[g], pt[g + 1], pt[g + 2], pt[g + 3]
            s0 = s1 = s2 = s3 = 0.0
            for j in range(m):
                zj = z[j]
                s0 += zj * p0[j]
                s1 += zj * p1[j]
                s2 += zj * p2[j]
                s3 += zj * p3[j]
            t[g], t[g + 1], t[g + 2], t[g + 3] = s0, s1, s2, s3
        if statistics:
            s = 0.0
            for k in range(a):
                s += t[k] * t[k] * inv_eigenvalues[k]
            t2[i] = s
            spe[i] = 0.0
        if want_t2:  # ξ_jᵀ P Λ⁻¹ t, squared and weighted
            for j in range(m):
                r[j] = 0.0
            for g in range(0, a, 4):
                p0, p1, p2, p3 = pt[g], pt[g + 1], pt[g + 2], pt[g + 3]
                u0, u1 = t[g] * inv_eigenvalues[g], t[g + 1] * inv_eigenvalues[g + 1]
                u2, u3 = t[g + 2] * inv_eigenvalues[g + 2], t[g + 3] * inv_eigenvalues[g + 3]
                for j in range(m):
                    r[j] += u0 * p0[j] + u1 * p1[j] + u2 * p2[j] + u3 * p3[j]
            for j in range(m):
                rbc_t2[i, j] = r[j] * r[j] * rbc_weight_t2[j]
        if residual:  # z becomes the residual e = z − P t
            for g in range(0, a, 4):
                p0, p1, p2, p3 = pt[g], pt[g + 1], pt[g + 2], pt[g + 3]
                t0, t1, t2g, t3 = t[g], t[g + 1], t[g + 2], t[g + 3]
                for j in range(m):
                    z[j] -= t0 * p0[j] + t1 * p1[j] + t2g * p2[j] + t3 * p3[j]
            if statistics and has_residual:
                s = 0.0
                for j in range(m):
                    s += z[j] * z[j]
                spe[i] = s
            if want_spe:
                for j in range(m):
                    rbc_spe[i, j] = z[j] * z[j] * rbc_weight_spe[j]


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
def _rows4(x, i0, i1, mean, inv_scale, pt, inv_eigenvalues, has_residual, rbc_weight_t2, rbc_weight_spe,
           z, t2, spe, rbc_t2, rbc_spe):
    """`_rows` for up to four components (`pt` padded to four rows), the usual case: the loadings'
    rows taken once for all the rows, the residual kept in a register (no stores to check for
    aliasing in the inner loops)."""
    m = x.shape[1]
    statistics, want_t2, want_spe = t2.size > 0, rbc_t2.size > 0, rbc_spe.size > 0
    residual = (statistics and has_residual) or want_spe
    p0, p1, p2, p3 = pt[0], pt[1], pt[2], pt[3]
    w0, w1, w2, w3 = inv_eigenvalues[0], inv_eigenvalues[1], inv_eigenvalues[2], inv_eigenvalues[3]
    for i in range(i0, i1):
        s0 = s1 = s2 = s3 = 0.0
        for j in range(m):
            zj = (x[i, j] - mean[j]) * inv_scale[j]
            z[j] = zj
            s0 += zj * p0[j]
            s1 += zj * p1[j]
            s2 += zj * p2[j]
            s3 += zj * p3[j]
        if statistics:
            t2[i] = s0 * s0 * w0 + s1 * s1 * w1 + s2 * s2 * w2 + s3 * s3 * w3
            spe[i] = 0.0
        if want_t2:  # ξ_jᵀ P Λ⁻¹ t, squared and weighted
            u0, u1, u2, u3 = s0 * w0, s1 * w1, s2 * w2, s3 * w3
            for j in range(m):
                r = u0 * p0[j] + u1 * p1[j] + u2 * p2[j] + u3 * p3[j]
                rbc_t2[i, j] = r * r * rbc_weight_t2[j]
        if residual:
            q = 0.0
            for j in range(m):
                e = z[j] - (s0 * p0[j] + s1 * p1[j] + s2 * p2[j] + s3 * p3[j])
                q += e * e
                if want_spe:
                    rbc_spe[i, j] = e * e * rbc_weight_spe[j]
            if statistics and has_residual:
                spe[i] = q


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
def _rows4_orthonormal(x, i0, i1, mean, inv_scale, pt, inv_eigenvalues, has_residual, t2, spe):
    """T² and SPE of rows i0:i1 for up to four orthonormal loadings (`pt` padded to four rows) in one
    pass over each row: SPE = ‖z‖² − ‖t‖² (Pythagoras, P orthonormal), the row's residual itself
    where that difference loses digits (below `CANCELLATION` of ‖z‖²: fewer than two of sixteen)."""
    m = x.shape[1]
    p0, p1, p2, p3 = pt[0], pt[1], pt[2], pt[3]
    w0, w1, w2, w3 = inv_eigenvalues[0], inv_eigenvalues[1], inv_eigenvalues[2], inv_eigenvalues[3]
    for i in range(i0, i1):
        s0 = s1 = s2 = s3 = 0.0
        zz = 0.0
        for j in range(m):
            zj = (x[i, j] - mean[j]) * inv_scale[j]
            s0 += zj * p0[j]
            s1 += zj * p1[j]
            s2 += zj * p2[j]
            s3 += zj * p3[j]
            zz += zj * zj
        t2[i] = s0 * s0 * w0 + s1 * s1 * w1 + s2 * s2 * w2 + s3 * s3 * w3
        if not has_residual:
            spe[i] = 0.0
            continue
        q = zz - (s0 * s0 + s1 * s1 + s2 * s2 + s3 * s3)
        if not q >= CANCELLATION * zz:  # (also NaN: the residual itself propagates it)
            q = 0.0
            for j in range(m):
                e = (x[i, j] - mean[j]) * inv_scale[j] - (s0 * p0[j] + s1 * p1[j] + s2 * p2[j] + s3 * p3[j])
                q += e * e
        spe[i] = q


@numba.njit(cache=True, parallel=True, nogil=True)
def _fused(x, mean, inv_scale, pt, inv_eigenvalues, has_residual, rbc_weight_t2, rbc_weight_spe,
           t2, spe, rbc_t2, rbc_spe, orthonormal):
    n, m = x.shape
    a = pt.shape[0]
    one_pass = orthonormal and a == 4 and t2.size > 0 and rbc_t2.size == 0 and rbc_spe.size == 0
    for b in numba.prange((n + BLOCK - 1) // BLOCK):
        i0, i1 = b * BLOCK, min(n, (b + 1) * BLOCK)
        if one_pass:
            _rows4_orthonormal(x, i0, i1, mean, inv_scale, pt, inv_eigenvalues, has_residual, t2, spe)
        elif a == 4:
            _rows4(x, i0, i1, mean, inv_scale, pt, inv_eigenvalues, has_residual, rbc_weight_t2, rbc_weight_spe,
                   np.empty(m), t2, spe, rbc_t2, rbc_spe)
        else:
            _rows(x, i0, i1, mean, inv_scale, pt, inv_eigenvalues, has_residual, rbc_weight_t2, rbc_weight_spe,
                  np.empty(m), np.empty(m), np.empty(a), t2, spe, rbc_t2, rbc_spe)


def fused(x, mean, inv_scale, loadings_t, inv_eigenvalues, has_residual, statistics, rbc_weight_t2,
          rbc_weight_spe, orthonormal=False):
    """(t2, spe, rbc_t2, rbc_spe): each None unless asked for (`statistics`; a weight not None).
    `orthonormal`: the loadings' rows are orthonormal (a PCA's), which allows the one-pass T² + SPE."""
    n, m = x.shape
    a = loadings_t.shape[0]
    padded = -(-a // 4) * 4
    pt, inv_lam = np.zeros((padded, m)), np.zeros(padded)  # zero components add exact zeros
    pt[:a], inv_lam[:a] = loadings_t, inv_eigenvalues
    empty1, empty2 = np.empty(0), np.empty((0, m))
    t2, spe = (np.empty(n), np.empty(n)) if statistics else (empty1, empty1)
    c_t2 = np.empty((n, m)) if rbc_weight_t2 is not None else empty2
    c_spe = np.empty((n, m)) if rbc_weight_spe is not None else empty2
    _fused(x, mean, inv_scale, pt, inv_lam, bool(has_residual),
           empty1 if rbc_weight_t2 is None else rbc_weight_t2, empty1 if rbc_weight_spe is None else rbc_weight_spe,
           t2, spe, c_t2, c_spe, bool(orthonormal))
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
def score_one_packed(x, packed, a):
    """`score_one` with the model in one array (fewer arguments to unbox per call): the mean, the
    inverse scale, the inverse eigenvalues, then P row by row (`kernels.pack_one`)."""
    m = x.shape[0]
    return score_one(x, packed[:m], packed[m:2 * m], packed[2 * m + a:].reshape((m, a)), packed[2 * m:2 * m + a],
                     a < m)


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
