"""Naming components after an alarm: order by contributions, stop by reconstruction.

Rule (documented, fault-agnostic): rank the components by their mean contribution over the
alarmed samples (the contribution method is an option). Then add components in that order to a set
S until reconstructing the variables of S (treating them as unknown and replacing them by the
values most consistent with the healthy model) brings the monitor back in control: the median
over the alarmed samples of max(T²/T²_lim, SPE/SPE_lim) falls to 1 or below. The named components
are S. Reconstruction minimises the combined index phi = T²/T²_lim + SPE/SPE_lim (Yue and Qin 2001),
as in reconstruction-based contributions (Alcala and Qin 2009) generalised to several variables.
"""

from __future__ import annotations

import numpy as np

from quadfdd.fdd.rules import monitor_ratio


def index_matrices(monitor):
    """(M_t2, M_spe) with T² = z M_t2 zᵀ and SPE = z M_spe zᵀ for scaled samples z."""
    p = monitor.components_.T
    lam = monitor.eigenvalues_[: monitor.n_components_]
    m_t2 = (p / lam) @ p.T
    m_spe = np.eye(p.shape[0]) - p @ p.T
    return m_t2, m_spe


def reconstructed_ratio(monitor, z, subset, matrices=None) -> np.ndarray:
    """max(T²/limit, SPE/limit) per sample after reconstructing the variables in `subset` (indices); `matrices`:
    the monitor's `index_matrices` and `combined_index` (M_t2, M_spe, phi) when the caller has them."""
    m_t2, m_spe, phi = matrices if matrices is not None else _matrices(monitor)
    if len(subset):
        xi = np.eye(z.shape[1])[:, list(subset)]
        g = xi.T @ phi @ xi
        f = np.linalg.lstsq(g, xi.T @ phi @ z.T, rcond=None)[0]
        z = z - (xi @ f).T
    t2 = np.einsum("ij,jk,ik->i", z, m_t2, z)
    spe = np.einsum("ij,jk,ik->i", z, m_spe, z)
    return monitor_ratio(monitor, t2, spe)


def _matrices(monitor):
    """(M_t2, M_spe, phi): `index_matrices` and the combined index T²/limit + SPE/limit as a quadratic form."""
    m_t2, m_spe = index_matrices(monitor)
    phi = m_t2 / monitor.t2_limit_ + (m_spe / monitor.spe_limit_ if monitor.spe_limit_ > 0 else 0.0)
    return m_t2, m_spe, phi


def name_components(monitor, z, ranking, variables_of, max_components=None, share=None):
    """Smallest prefix of `ranking` whose reconstruction brings the alarmed samples back in control.

    With `share` (in (0, 1)), a prefix also suffices when its reconstruction removes at least that
    share of the median statistic: a fault thousands of times over the limit (a short healthy
    training window, a vehicle losing a motor) leaves any subset "out of control" by the first rule.

    Parameters
    ----------
    monitor : fitted PCAMonitor
    z : ndarray of shape (n_alarmed, n_features)
        Scaled alarmed samples.
    ranking : list of int
        Components, best first.
    variables_of : dict int -> list of int
        Column indices of each component's variables.

    Returns
    -------
    named : list of int
    explained : bool
        Whether the named set brings the samples back in control.
    trace : list of float
        The median ratio after each addition (first entry: nothing reconstructed).
    """
    n_feat = z.shape[1]
    limit = max_components if max_components is not None else len(ranking)
    subset: list[int] = []
    named: list[int] = []
    matrices = _matrices(monitor)  # (the same for every subset tried)
    trace = [float(np.median(reconstructed_ratio(monitor, z, [], matrices)))]
    for comp in ranking[:limit]:
        if len(subset) + len(variables_of[comp]) >= n_feat:
            break  # reconstructing every variable explains anything: no information left
        named.append(comp)
        subset += variables_of[comp]
        trace.append(float(np.median(reconstructed_ratio(monitor, z, subset, matrices))))
        if trace[-1] <= 1.0 or (share is not None and trace[-1] <= (1.0 - share) * trace[0]):
            return named, True, trace
    return named, False, trace


#: residual loadings of the components within this ratio of each other are too even to rank
EVEN_LOADINGS = 1.1


def degenerate(monitor, variables, component_of) -> bool:
    """Whether a stage's per-sample residual space cannot rank its components: fewer residual directions
    than components, or each component's residual weight (the diagonal of I - P Pᵀ over its variables)
    within `EVEN_LOADINGS` of the others'."""
    comps: dict = {}
    for j, var in enumerate(variables):
        c = component_of(var)
        if c is not None:
            comps.setdefault(c, []).append(j)
    if not comps:
        return False
    if len(variables) - int(monitor.n_components_) < len(comps):
        return True
    weight = np.diag(index_matrices(monitor)[1])
    w = np.array([weight[js].sum() for js in comps.values()])
    return bool(w.min() > 0 and w.max() / w.min() < EVEN_LOADINGS)
