"""How many principal components to keep: cumulative percent variance, Horn's parallel analysis."""

from __future__ import annotations

import numbers

import numpy as np

from quadfdd.core.errors import QuadfddError


def n_components_cpv(eigenvalues, fraction: float) -> int:
    """Smallest A whose leading A eigenvalues explain at least `fraction` of the total variance.

    Cumulative percent variance (Jackson 1991, "A user's guide to principal components", §2.8.5).

    Parameters
    ----------
    eigenvalues : array-like of shape (m,)
        Eigenvalues of the covariance, in decreasing order.
    fraction : float
        Target share of variance in (0, 1), e.g. 0.90.

    Returns
    -------
    int
        A in [1, m].
    """
    if not 0.0 < float(fraction) < 1.0:
        raise QuadfddError(f"a variance fraction must lie in (0, 1), got {fraction!r}")
    lam = np.clip(np.asarray(eigenvalues, dtype=float), 0.0, None)
    share = np.cumsum(lam) / lam.sum()
    # a tolerance so that a share equal to the target in exact arithmetic is not missed by rounding
    return int(np.searchsorted(share, float(fraction) - 1e-12) + 1)


def parallel_analysis_eigenvalues(n_samples: int, n_features: int, n_iter: int = 100,
                                  quantile: float | None = None, random_state=None) -> np.ndarray:
    """Reference eigenvalues of correlation matrices of uncorrelated normal data of the same size.

    Horn (1965), "A rationale and test for the number of factors in factor analysis",
    Psychometrika 30(2). The scatter matrix of n centred independent N(0, I_m) samples is
    Wishart(n − 1, I_m), so it is drawn directly (Bartlett decomposition, cost independent of n)
    instead of generating n × m data; its correlation matrix is exactly that of such data.

    Parameters
    ----------
    n_samples, n_features : int
        n and m of the training data (n > m).
    n_iter : int
        Number of simulated correlation matrices.
    quantile : float or None
        None for the mean eigenvalue at each rank (Horn's rule), or a quantile such as 0.95
        (Glorfeld 1995's stricter variant).
    random_state : None, int or numpy.random.Generator
        Seed of the simulation.

    Returns
    -------
    ndarray of shape (n_features,)
        Reference eigenvalue at each rank, decreasing.
    """
    n, m, n_iter = int(n_samples), int(n_features), int(n_iter)
    if n <= m:
        raise QuadfddError(f"parallel analysis needs more samples than variables (n={n}, m={m})")
    if n_iter < 1:
        raise QuadfddError(f"parallel analysis needs at least one iteration, got {n_iter}")
    from scipy import stats

    rng = np.random.default_rng(random_state)
    scatter = stats.wishart(df=n - 1, scale=np.eye(m)).rvs(size=n_iter, random_state=rng)
    scatter = np.reshape(scatter, (n_iter, m, m))  # rvs squeezes m == 1 and n_iter == 1
    d = 1.0 / np.sqrt(np.einsum("kii->ki", scatter))
    corr = scatter * d[:, :, None] * d[:, None, :]
    lam = np.linalg.eigvalsh(corr)[:, ::-1]
    if quantile is None:
        return lam.mean(axis=0)
    if not 0.0 < float(quantile) < 1.0:
        raise QuadfddError(f"the parallel-analysis quantile must lie in (0, 1), got {quantile!r}")
    return np.quantile(lam, float(quantile), axis=0)


def n_components_parallel_analysis(eigenvalues, n_samples: int, n_iter: int = 100,
                                   quantile: float | None = None, random_state=None) -> int:
    """Number of leading eigenvalues above those of random data of the same size (Horn 1965).

    Counts components from the first while the data's eigenvalue exceeds the reference from
    `parallel_analysis_eigenvalues`; at least one component is kept.

    Parameters
    ----------
    eigenvalues : array-like of shape (m,)
        Eigenvalues of the correlation matrix of the training data, decreasing.
    n_samples : int
        n, the number of training samples.
    n_iter, quantile, random_state
        As in `parallel_analysis_eigenvalues`.

    Returns
    -------
    int
        A in [1, m].
    """
    lam = np.asarray(eigenvalues, dtype=float)
    reference = parallel_analysis_eigenvalues(n_samples, lam.size, n_iter, quantile, random_state)
    above = lam > reference
    count = lam.size if above.all() else int(np.argmin(above))
    return max(count, 1)


def principal_axes(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (decreasing, >= 0) and eigenvectors (columns) of the covariance of scaled `z`."""
    n = z.shape[0]
    cov = (z.T @ z) / (n - 1)
    eigenvalues, vectors = np.linalg.eigh((cov + cov.T) / 2)
    order = np.argsort(eigenvalues)[::-1]
    eigenvalues, vectors = np.clip(eigenvalues[order], 0.0, None), vectors[:, order]
    # fix each axis' sign so that its largest |entry| is positive: results are reproducible
    pivots = np.argmax(np.abs(vectors), axis=0)
    vectors *= np.sign(vectors[pivots, np.arange(vectors.shape[1])])
    return eigenvalues, vectors


def choose_n_components(n_components, eigenvalues, n_samples: int, pa_iter: int = 100, pa_quantile=None,
                        random_state=None) -> int:
    """A from `PCAMonitor`'s `n_components`: an int as given, a variance fraction (`n_components_cpv`)
    or ``"pa"`` (`n_components_parallel_analysis`)."""
    m = len(eigenvalues)
    if n_components == "pa":
        return n_components_parallel_analysis(eigenvalues, n_samples, pa_iter, pa_quantile, random_state)
    if isinstance(n_components, numbers.Integral):
        if n_components > m:
            raise QuadfddError(f"n_components={n_components} exceeds the {m} variables of the training data")
        return int(n_components)
    return n_components_cpv(eigenvalues, float(n_components))
