"""Variable contributions to T² and SPE: which variables drive an out-of-control statistic.

All functions take samples already centred and scaled as in the model (``z``, shape (n, m)), the
loadings ``P`` (m, A) and, for T², the retained eigenvalues λ (A,). Both statistics are quadratic
forms ``Index(z) = z M zᵀ`` (T²: M = P Λ⁻¹ Pᵀ; SPE: M = I − P Pᵀ), so two of the methods
take the same form for both (Alcala & Qin 2011, "Analysis and generalization of fault diagnosis
methods for process monitoring", J. Process Control 21(3)):

- complete decomposition: c_j = (ξ_jᵀ M^½ z)², summing to the index;
- reconstruction-based contribution (RBC): c_j = (ξ_jᵀ M z)² / (ξ_jᵀ M ξ_j), the decrease of the
  index when z is reconstructed along variable j (Alcala & Qin 2009, "Reconstruction-based
  contribution for process monitoring", Automatica 45(7)).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from quadfdd.core.errors import QuadfddError


def t2_contributions_kourti_macgregor(z, loadings, eigenvalues) -> np.ndarray:
    """T² contributions of the paper's Eq. 12: Σ_a max(0, (t_a / λ_a) p_ja z_j).

    Kourti & MacGregor (1996), "Multivariate SPC methods for process and product monitoring",
    J. Quality Technology 28(4): the contribution of variable j to score a is (t_a/λ_a) p_ja z_j;
    contributions of sign opposite to the score are set to zero and the rest summed over the
    retained components. Rows therefore sum to at least T².

    Parameters
    ----------
    z : ndarray of shape (n, m)
        Scaled samples.
    loadings : ndarray of shape (m, A)
        Retained loadings P (columns are components).
    eigenvalues : ndarray of shape (A,)
        Retained eigenvalues λ.

    Returns
    -------
    ndarray of shape (n, m)
        Non-negative contributions.
    """
    scores_over_lambda = (z @ loadings) / eigenvalues
    out = np.zeros_like(z)
    part = np.empty_like(z)
    for a in range(loadings.shape[1]):
        # one component at a time keeps memory at n × m instead of n × A × m
        np.multiply(z, loadings[:, a], out=part)
        part *= scores_over_lambda[:, a, None]
        np.maximum(part, 0.0, out=part)
        out += part
    return out


def t2_contributions_complete(z, loadings, eigenvalues) -> np.ndarray:
    """Complete decomposition of T²: c_j = (ξ_jᵀ (P Λ^-½ Pᵀ) z)², summing exactly to T².

    Alcala & Qin (2011), J. Process Control 21(3).

    Parameters
    ----------
    z : ndarray of shape (n, m)
    loadings : ndarray of shape (m, A)
    eigenvalues : ndarray of shape (A,)

    Returns
    -------
    ndarray of shape (n, m)
    """
    half = (loadings / np.sqrt(eigenvalues)) @ loadings.T
    return (z @ half) ** 2


def t2_contributions_rbc(z, loadings, eigenvalues) -> np.ndarray:
    """Reconstruction-based contributions to T²: (ξ_jᵀ D z)² / D_jj with D = P Λ⁻¹ Pᵀ.

    Alcala & Qin (2009), Automatica 45(7).

    Parameters
    ----------
    z : ndarray of shape (n, m)
    loadings : ndarray of shape (m, A)
    eigenvalues : ndarray of shape (A,)

    Returns
    -------
    ndarray of shape (n, m)
        Zero for a variable outside the model subspace (D_jj = 0), which T² cannot see.
    """
    d = (loadings / eigenvalues) @ loadings.T
    diagonal = np.diag(d)
    return _rbc(z @ d, diagonal, float(diagonal.max()))


def spe_contributions_signed(z, loadings) -> np.ndarray:
    """SPE contributions of the paper's Eq. 13: sign(e_j) e_j² / SPE, e = z (I − P Pᵀ).

    Absolute values sum to 1 on each row whose SPE is positive; rows with SPE = 0 are zero.

    Parameters
    ----------
    z : ndarray of shape (n, m)
    loadings : ndarray of shape (m, A)

    Returns
    -------
    ndarray of shape (n, m)
        Signed shares in [-1, 1].
    """
    e = residuals(z, loadings)
    squared = e * e
    spe = squared.sum(axis=1, keepdims=True)
    share = np.divide(squared, spe, out=np.zeros_like(squared), where=spe > 0)
    return np.sign(e) * share


def spe_contributions_complete(z, loadings) -> np.ndarray:
    """Complete decomposition of SPE: e_j², summing exactly to SPE (M^½ = M, M idempotent).

    Parameters
    ----------
    z : ndarray of shape (n, m)
    loadings : ndarray of shape (m, A)

    Returns
    -------
    ndarray of shape (n, m)
    """
    e = residuals(z, loadings)
    return e * e


def spe_contributions_rbc(z, loadings) -> np.ndarray:
    """Reconstruction-based contributions to SPE: e_j² / (1 − Σ_a p_ja²).

    Alcala & Qin (2009), Automatica 45(7): with M = I − P Pᵀ, ξ_jᵀ M z = e_j and
    ξ_jᵀ M ξ_j = 1 − Σ_a p_ja².

    Parameters
    ----------
    z : ndarray of shape (n, m)
    loadings : ndarray of shape (m, A)

    Returns
    -------
    ndarray of shape (n, m)
        Zero for a variable lying wholly in the model subspace, which SPE cannot see.
    """
    # 1 − Σ p² lies in [0, 1]: 1 is the scale against which rounding is judged
    return _rbc(residuals(z, loadings), 1.0 - np.einsum("ja,ja->j", loadings, loadings), 1.0)


def residuals(z, loadings) -> np.ndarray:
    """Residuals e = z − (z P) Pᵀ of scaled samples, at O(m·A) per sample."""
    return z - (z @ loadings) @ loadings.T


def group_contributions(contributions, groups: Mapping[str, Sequence]) -> pd.DataFrame:
    """Sum contributions within groups of variables (the coarse level's variable types).

    Parameters
    ----------
    contributions : DataFrame of shape (n, m) or ndarray
        Per-variable contributions, e.g. from `PCAMonitor.contributions`. An ndarray's columns
        are addressed by position.
    groups : mapping of str to list
        Group name -> the column names (or positions) it sums. For signed contributions
        (SPE, method "paper"), pass ``contributions.abs()`` to sum magnitudes.

    Returns
    -------
    DataFrame of shape (n, len(groups))
        One column per group, in the order of `groups`, same index as `contributions`.
    """
    frame = contributions if isinstance(contributions, pd.DataFrame) else pd.DataFrame(
        np.asarray(contributions))
    if not groups:
        raise QuadfddError("group_contributions needs at least one group")
    known = set(frame.columns)
    missing = sorted({str(c) for cols in groups.values() for c in cols if c not in known})
    if missing:
        raise QuadfddError(f"groups name variables that are not among the contributions: "
                           f"{missing}; available: {[str(c) for c in frame.columns]}")
    empty = [name for name, cols in groups.items() if len(cols) == 0]
    if empty:
        raise QuadfddError(f"groups {empty} list no variables")
    return pd.DataFrame({name: frame[list(cols)].sum(axis=1) for name, cols in groups.items()},
                        index=frame.index)


def _rbc(projected, diagonal, reference: float) -> np.ndarray:
    """(ξ_jᵀ M z)² / M_jj, zero where M_jj vanishes next to `reference` (a direction the index
    cannot see)."""
    visible = diagonal > 1e-10 * reference
    safe = np.where(visible, diagonal, 1.0)
    return np.where(visible, projected**2 / safe, 0.0)


STATISTICS = ("t2", "spe")
METHODS = ("paper", "complete", "rbc")
#: (statistic, method) -> contributions(z, loadings, kept eigenvalues) of a block of scaled samples
CONTRIBUTIONS = {
    ("t2", "paper"): t2_contributions_kourti_macgregor,
    ("t2", "complete"): t2_contributions_complete,
    ("t2", "rbc"): t2_contributions_rbc,
    ("spe", "paper"): lambda z, p, lam: spe_contributions_signed(z, p),
    ("spe", "complete"): lambda z, p, lam: spe_contributions_complete(z, p),
    ("spe", "rbc"): lambda z, p, lam: spe_contributions_rbc(z, p),
}
