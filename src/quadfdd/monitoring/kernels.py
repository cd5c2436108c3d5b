"""Fused kernels of the PCA statistics: T², SPE and reconstruction-based contributions from raw samples.

Each kernel reads the unscaled samples once, scales a row into a small buffer, projects it and writes
the outputs: no n × m temporaries. Two implementations compute the same numbers:

- numba (the ``speed`` extra): rows in parallel over blocks, compiled once and cached on disk; no
  BLAS call inside, so BLAS threads never compete with numba's;
- numpy: the same arithmetic block by block into preallocated buffers (the fallback, and the
  reference the compiled kernels are tested against to 1e-12).

`fused` (T², SPE and both RBC contributions in one pass, each on request) picks numba for long
inputs when it is installed, `score_one` always when it is installed. Inputs are trusted here (checked
by `PCAMonitor`); non-finite samples show up as non-finite outputs, which the caller turns into an
error naming the columns.
"""

from __future__ import annotations

import contextlib
import functools

import numpy as np

from quadfdd.core.threads import one_blas_thread

_BLOCK = 1 << 13  # rows per block of the numpy path (as before the kernels: the same numbers)
#: below this many rows the numpy path is as fast and spares loading numba (about 1 s per process)
COMPILED_MIN_ROWS = 1 << 15


@functools.cache
def numba_kernels():
    """The compiled kernels' module (`quadfdd.monitoring.compiled`), or None when numba is not installed."""
    try:
        from quadfdd.monitoring import compiled
    except ImportError:
        return None
    return compiled


def have_numba() -> bool:
    """Whether the compiled kernels are available (numba installed)."""
    return numba_kernels() is not None


# ---------------------------------------------------------------------------------------- numpy
@np.errstate(invalid="ignore", over="ignore")  # a non-finite sample: its outputs say so, the caller names it
def fused_numpy(x, mean, inv_scale, loadings_t, inv_eigenvalues, has_residual, statistics=True,
                rbc_weight_t2=None, rbc_weight_spe=None):
    """T², SPE and reconstruction-based contributions of raw samples, block by block into buffers.

    Parameters
    ----------
    x : ndarray of shape (n, m)
        Raw (unscaled) samples.
    mean, inv_scale : ndarray of shape (m,)
        Training mean and 1 / standard deviation.
    loadings_t : ndarray of shape (A, m)
        Retained loadings, one row per component.
    inv_eigenvalues : ndarray of shape (A,)
    has_residual : bool
        False when A = m (SPE identically zero).
    statistics : bool
        Compute T² and SPE.
    rbc_weight_t2, rbc_weight_spe : ndarray of shape (m,), optional
        `rbc_weights` of T² and SPE: compute those contributions (Alcala & Qin 2009).

    Returns
    -------
    t2, spe : ndarray of shape (n,) or None
    rbc_t2, rbc_spe : ndarray of shape (n, m) or None
    """
    n, m = x.shape
    loadings = np.ascontiguousarray(loadings_t.T)
    t2, spe = (np.empty(n), np.zeros(n)) if statistics else (None, None)
    c_t2 = None if rbc_weight_t2 is None else np.empty((n, m))
    c_spe = None if rbc_weight_spe is None else np.empty((n, m))
    z = np.empty((min(n, _BLOCK), m))
    for start in range(0, n, _BLOCK):
        stop = min(start + _BLOCK, n)
        block = z[: stop - start]
        np.subtract(x[start:stop], mean, out=block)
        block *= inv_scale
        t = block @ loadings
        if statistics:
            t2[start:stop] = (t * t) @ inv_eigenvalues
        if (statistics and has_residual) or c_spe is not None:
            e = block - t @ loadings_t
            if statistics and has_residual:
                spe[start:stop] = np.einsum("ij,ij->i", e, e)
            if c_spe is not None:
                np.multiply(e, e, out=c_spe[start:stop])
                c_spe[start:stop] *= rbc_weight_spe
        if c_t2 is not None:
            projected = (t * inv_eigenvalues) @ loadings_t
            np.multiply(projected, projected, out=c_t2[start:stop])
            c_t2[start:stop] *= rbc_weight_t2
    return t2, spe, c_t2, c_spe


@np.errstate(invalid="ignore", over="ignore")
def ordered_numpy(x, mean, inv_scale, loadings_t, inv_eigenvalues, has_residual):
    """T² and SPE of raw samples `x` (n, m) as `fused_numpy`, but each sum over its terms in their order (the
    variables, then the components), vectorised over the samples: the arithmetic of one sample's own loop
    (``t_c = Σ_j z_j p_cj``, ``T² = Σ_c t_c² / λ_c``, ``e_j = z_j − Σ_c t_c p_cj``, ``SPE = Σ_j e_j²``), which
    the scorer's compiled core runs (`quadfdd.flight.scoring.loops.sample_segment.stage_rows`), bit for bit.
    BLAS blocks its sums and fuses multiply-adds, so its last digits differ; this costs a numpy call per
    variable and component instead."""
    z = (np.asarray(x, dtype=float) - mean) * inv_scale
    # (m, n): each variable's samples side by side. `quadfdd.core.ordered.in_order_product` sums the same way on
    # the (n, m) layout, 1.5x slower here (strided columns): the loops below are its arithmetic, transposed
    z = np.ascontiguousarray(z.T)
    a, m = loadings_t.shape
    t = np.zeros((a, z.shape[1]))
    for j in range(m):
        t += loadings_t[:, j:j + 1] * z[j]
    t2 = np.zeros(z.shape[1])
    for c in range(a):
        t2 += t[c] * t[c] * inv_eigenvalues[c]
    spe = np.zeros(z.shape[1])
    if has_residual:
        e = z.copy()
        for c in range(a):
            e -= loadings_t[c][:, None] * t[c]
        for j in range(m):
            spe += e[j] * e[j]
    return t2, spe


def score_one_numpy(x, mean, inv_scale, loadings, inv_eigenvalues, has_residual):
    """T² and SPE of one raw sample `x` (m,); `loadings` is P, shape (m, A)."""
    z = (x - mean) * inv_scale
    t = z @ loadings
    e = z - loadings @ t
    return float((t * t) @ inv_eigenvalues), float(e @ e) if has_residual else 0.0


def rbc_weights(loadings_t, inv_eigenvalues, statistic) -> np.ndarray:
    """1 / ξ_jᵀ M ξ_j per variable of "t2" or "spe", 0 where the statistic cannot see variable j.

    T²: M = P Λ⁻¹ Pᵀ, so the contribution is (ξ_jᵀ M z)² / M_jj; SPE: M = I − P Pᵀ, ξ_jᵀ M z = e_j
    and M_jj = 1 − Σ_a p_ja². A diagonal below 1e-10 of its largest value (of 1 for SPE) is a
    direction the statistic cannot see.
    """
    if statistic == "t2":
        diagonal = np.einsum("aj,a,aj->j", loadings_t, inv_eigenvalues, loadings_t)
        reference = float(diagonal.max())
    else:
        diagonal, reference = 1.0 - np.einsum("aj,aj->j", loadings_t, loadings_t), 1.0
    visible = diagonal > 1e-10 * reference
    return np.where(visible, 1.0 / np.where(visible, diagonal, 1.0), 0.0)


# ------------------------------------------------------------------------------------- dispatch
def fused(x, mean, inv_scale, loadings_t, inv_eigenvalues, has_residual, statistics=True,
          rbc_weight_t2=None, rbc_weight_spe=None, orthonormal=False):
    """As `fused_numpy`, compiled when numba is installed and `x` has `COMPILED_MIN_ROWS` rows or more
    (`orthonormal`: the loadings' rows are orthonormal, which the compiled T² + SPE may use)."""
    long = x.shape[0] >= COMPILED_MIN_ROWS
    kernels = numba_kernels() if long else None
    if kernels is None:
        with one_blas_thread() if long else contextlib.nullcontext():
            return fused_numpy(x, mean, inv_scale, loadings_t, inv_eigenvalues, has_residual, statistics,
                               rbc_weight_t2, rbc_weight_spe)
    return kernels.fused(x, mean, inv_scale, loadings_t, inv_eigenvalues, has_residual, statistics,
                         rbc_weight_t2, rbc_weight_spe, orthonormal)


def pack_one(mean, inv_scale, loadings, inv_eigenvalues) -> np.ndarray:
    """The arrays of `score_one` in one, for `score_one_packed`: mean, 1/scale, 1/λ, then P (m, A) by rows."""
    return np.concatenate([mean, inv_scale, inv_eigenvalues, np.ascontiguousarray(loadings).ravel()])


def score_one_packed(x, packed, a):
    """`score_one` of a float sample with `pack_one`'s array and A components (compiled when numba is installed)."""
    kernels = numba_kernels()
    if kernels is None:
        m = x.shape[0]
        return score_one_numpy(x, packed[:m], packed[m:2 * m], packed[2 * m + a:].reshape(m, a),
                               packed[2 * m:2 * m + a], a < m)
    return kernels.score_one_packed(x, packed, a)


def score_one(x, mean, inv_scale, loadings, inv_eigenvalues, has_residual):
    """T² and SPE of one raw sample (m,) as floats, `loadings` P (m, A): compiled when numba is installed."""
    kernels = numba_kernels()
    if kernels is None:
        return score_one_numpy(x, mean, inv_scale, loadings, inv_eigenvalues, has_residual)
    return kernels.score_one(x, mean, inv_scale, loadings, inv_eigenvalues, has_residual)


def stacked_statistics_numpy(m_, w, pt, p, l_, e_):
    """T² and SPE of several monitors at once from one affine map (the live path's `LinearStages`).

    z = M w (every stage's scaled variables), t = Pᵀ z (block-diagonal loadings), T² = L (t∘t) with
    L holding 1/λ per stage row, e = z − P t, SPE = E (e∘e) with E selecting each stage's variables.
    """
    z = m_ @ w
    t = pt @ z
    e = z - p @ t
    return l_ @ (t * t), e_ @ (e * e)


def stacked_statistics(m_, w, pt, p, l_, e_):
    """As `stacked_statistics_numpy`, compiled when numba is installed."""
    kernels = numba_kernels()
    if kernels is None:
        return stacked_statistics_numpy(m_, w, pt, p, l_, e_)
    return kernels.stacked_statistics(m_, w, pt, p, l_, e_)
