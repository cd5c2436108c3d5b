"""Control limits of the T² and SPE statistics: one small pure function per formula.

Each takes the confidence level `alpha` (e.g. 0.99: the limit is the `alpha` quantile of the
statistic's distribution under normal operation) and returns a float.
"""

from __future__ import annotations

import math

import numpy as np

from quadfdd.core.errors import QuadfddError


def limit_ratios(t2, spe, t2_limit: float, spe_limit: float):
    """(T²/T²_lim, SPE/SPE_lim) per sample; the SPE ratio is 0 without a residual space (SPE limit 0)."""
    t2 = np.asarray(t2, dtype=float)
    spe = np.asarray(spe, dtype=float)
    spe_ratio = spe / spe_limit if spe_limit > 0 else np.zeros_like(spe)
    return t2 / t2_limit, spe_ratio


def limit_ratio(t2, spe, t2_limit: float, spe_limit: float) -> np.ndarray:
    """max(T²/T²_lim, SPE/SPE_lim) per sample (`limit_ratios`): over 1 exactly where a statistic is over
    its limit."""
    return np.maximum(*limit_ratios(t2, spe, t2_limit, spe_limit))


# The distributions' quantiles by the scipy.special functions scipy.stats itself calls for them (the same
# numbers, bit for bit, on valid arguments), without importing scipy.stats: about a second of a fresh
# process's start on a loaded machine.

def normal_quantile(q):
    """The standard normal `q` quantile (``scipy.stats.norm.ppf``)."""
    from scipy import special

    return special.ndtri(q)


def normal_tail(z):
    """P(Z > z) of a standard normal Z (``scipy.stats.norm.sf``)."""
    from scipy import special

    return special.ndtr(-np.asarray(z, dtype=float))


def t_quantile(q, df):
    """The `q` quantile of Student's t with `df` degrees of freedom (``scipy.stats.t.ppf``)."""
    from scipy import special

    return special.stdtrit(df, q)


def t_tail(x, df):
    """P(T > x) of Student's T with `df` degrees of freedom (``scipy.stats.t.sf``)."""
    from scipy import special

    return special.stdtr(df, -np.asarray(x, dtype=float))


def chi2_quantile(q, df):
    """The `q` quantile of χ² with `df` degrees of freedom (``scipy.stats.chi2.ppf``)."""
    from scipy import special

    return 2.0 * special.gammaincinv(np.asarray(df, dtype=float) / 2.0, q)


def f_quantile(q, dfn, dfd):
    """The `q` quantile of F(`dfn`, `dfd`) (``scipy.stats.f.ppf``)."""
    from scipy import special

    return special.fdtri(dfn, dfd, q)


def t2_limit_f(n_components: int, n_samples: int, alpha: float = 0.99) -> float:
    """T² limit for a *new* observation: A (n² − 1) / (n (n − A)) · F(A, n − A; α).

    The distribution of Hotelling's T² for a new observation independent of the n training
    samples whose mean and covariance define it. Tracy, Young, Mason (1992), "Multivariate
    control charts for individual observations", J. Quality Technology 24(2); MacGregor &
    Kourti (1995), "Statistical process control of multivariate processes", Control Eng. Practice 3(3).

    Parameters
    ----------
    n_components : int
        A, the number of retained principal components (1 <= A < n).
    n_samples : int
        n, the number of training samples.
    alpha : float
        Confidence level in (0, 1).
    """
    a, n = _check_t2_args(n_components, n_samples, alpha)
    return float(a * (n * n - 1) / (n * (n - a)) * f_quantile(alpha, a, n - a))


def t2_limit_f_paper(n_components: int, n_samples: int, alpha: float = 0.99) -> float:
    """T² limit in the form printed in the paper: A (n − 1) / (n − A) · F(A, n − A; α).

    Wang, Jiang, Lu, Pan (2016), Nonlinear Analysis: Hybrid Systems 21, Eq. 11; also Chiang,
    Russell, Braatz (2001), "Fault detection and diagnosis in industrial systems", ch. 4. It
    omits the factor (n + 1)/n of the new-observation form (`t2_limit_f`), so it is slightly
    lower: it is exact when the mean is known and only the covariance is estimated (n − 1
    degrees of freedom), and ignores the variance the estimated training mean adds.

    Parameters
    ----------
    n_components : int
        A, the number of retained principal components (1 <= A < n).
    n_samples : int
        n, the number of training samples.
    alpha : float
        Confidence level in (0, 1).
    """
    a, n = _check_t2_args(n_components, n_samples, alpha)
    return float(a * (n - 1) / (n - a) * f_quantile(alpha, a, n - a))


def t2_limit_chi2(n_components: int, alpha: float = 0.99) -> float:
    """T² limit χ²_A(α): the large-sample limit of both F forms (known mean and covariance).

    Chiang, Russell, Braatz (2001), "Fault detection and diagnosis in industrial systems", ch. 4.

    Parameters
    ----------
    n_components : int
        A, the number of retained principal components (>= 1).
    alpha : float
        Confidence level in (0, 1).
    """
    _check_alpha(alpha)
    if int(n_components) < 1:
        raise QuadfddError(f"the T² limit needs at least one component, got {n_components}")
    return float(chi2_quantile(alpha, int(n_components)))


def spe_limit_jackson_mudholkar(residual_eigenvalues, alpha: float = 0.99) -> float:
    """SPE (Q) limit of Jackson and Mudholkar (1979).

    δ² = θ1 [c_α h0 √(2 θ2) / θ1 + 1 + θ2 h0 (h0 − 1) / θ1²]^(1/h0), with
    θi = Σ_j λj^i over the residual (discarded) eigenvalues, h0 = 1 − 2 θ1 θ3 / (3 θ2²) and c_α
    the standard normal α quantile. Jackson & Mudholkar (1979), "Control procedures for residuals
    associated with principal component analysis", Technometrics 21(3); the paper's Eq. 11.

    The paper prints c_α √(2 θ2 h0²), which equals c_α h0 √(2 θ2) for h0 > 0, the usual case. The
    signed form is used here because it stays right when h0 < 0 (one dominant residual
    eigenvalue among many small ones), where (Q/θ1)^h0 decreases with Q.

    Parameters
    ----------
    residual_eigenvalues : array-like of shape (m - A,)
        Eigenvalues of the covariance of the scaled training data not retained in the model.
    alpha : float
        Confidence level in (0, 1).

    Returns
    -------
    float
        The limit; 0.0 when there is no residual subspace (all eigenvalues zero or none).
    """
    _check_alpha(alpha)
    theta1, theta2, theta3 = _thetas(residual_eigenvalues)
    if theta1 == 0.0:
        return 0.0
    h0 = 1.0 - 2.0 * theta1 * theta3 / (3.0 * theta2**2)
    if abs(h0) < 1e-6:
        # (Q/θ1)^h0 degenerates to log(Q/θ1): its normal approximation gives the limit
        c = normal_quantile(alpha)
        return float(theta1 * math.exp(c * math.sqrt(2.0 * theta2) / theta1 - theta2 / theta1**2))
    c = normal_quantile(alpha)
    base = c * h0 * math.sqrt(2.0 * theta2) / theta1 + 1.0 + theta2 * h0 * (h0 - 1.0) / theta1**2
    if base <= 0.0:
        raise QuadfddError(
            "the Jackson-Mudholkar SPE limit is undefined for these residual eigenvalues "
            f"(h0 = {h0:.3g}); use spe_limit='box' or 'empirical'")
    return float(theta1 * base ** (1.0 / h0))


def spe_limit_box(residual_eigenvalues, alpha: float = 0.99) -> float:
    """SPE (Q) limit of Box (1954): g χ²_h(α) with g = θ2/θ1 and h = θ1²/θ2.

    Matches the first two moments of Q = Σ λj zj² by a scaled χ². Box (1954), "Some theorems on
    quadratic forms applied in the study of analysis of variance problems", Ann. Math. Statist.
    25(2); Nomikos & MacGregor (1995), "Multivariate SPC charts for monitoring batch processes",
    Technometrics 37(1).

    Parameters
    ----------
    residual_eigenvalues : array-like of shape (m - A,)
        Eigenvalues of the covariance of the scaled training data not retained in the model.
    alpha : float
        Confidence level in (0, 1).

    Returns
    -------
    float
        The limit; 0.0 when there is no residual subspace.
    """
    _check_alpha(alpha)
    theta1, theta2, _ = _thetas(residual_eigenvalues)
    if theta1 == 0.0:
        return 0.0
    g, h = theta2 / theta1, theta1**2 / theta2
    return float(g * chi2_quantile(alpha, h))


def empirical_limit(statistic, alpha: float = 0.99) -> float:
    """The α quantile (linear interpolation) of a statistic observed on normal training data.

    Distribution-free; needs enough samples for the tail: about 1/(1 − α) at the very least.

    Parameters
    ----------
    statistic : array-like of shape (n,)
        Values of T² or SPE on normal data.
    alpha : float
        Confidence level in (0, 1).
    """
    _check_alpha(alpha)
    values = np.asarray(statistic, dtype=float).ravel()
    if values.size == 0 or not np.all(np.isfinite(values)):
        raise QuadfddError("the empirical limit needs a non-empty array of finite values")
    return float(np.quantile(values, alpha))


def _thetas(residual_eigenvalues) -> tuple[float, float, float]:
    """θ1, θ2, θ3: sums of the first three powers of the residual eigenvalues (negatives clipped)."""
    lam = np.clip(np.asarray(residual_eigenvalues, dtype=float).ravel(), 0.0, None)
    if not np.all(np.isfinite(lam)):
        raise QuadfddError("residual eigenvalues must be finite")
    return float(lam.sum()), float((lam**2).sum()), float((lam**3).sum())


def _check_alpha(alpha) -> None:
    if not (isinstance(alpha, (int, float, np.floating)) and 0.0 < float(alpha) < 1.0):
        raise QuadfddError(f"alpha is a confidence level in (0, 1), e.g. 0.99; got {alpha!r}")


def _check_t2_args(n_components, n_samples, alpha) -> tuple[int, int]:
    _check_alpha(alpha)
    a, n = int(n_components), int(n_samples)
    if a < 1 or n <= a:
        raise QuadfddError(
            f"the F-based T² limit needs 1 <= components < samples, got A={a}, n={n}")
    return a, n


#: the rules `PCAMonitor` names its limits by
T2_LIMITS = ("f", "f-paper", "chi2", "empirical")
SPE_LIMITS = ("jackson-mudholkar", "box", "empirical")


def t2_limit(rule: str, n_components: int, n_samples: int, alpha: float, train=None) -> float:
    """The T² limit of one of `T2_LIMITS`; ``"empirical"`` takes the training statistic `train`."""
    if rule == "f":
        return t2_limit_f(n_components, n_samples, alpha)
    if rule == "f-paper":
        return t2_limit_f_paper(n_components, n_samples, alpha)
    if rule == "chi2":
        return t2_limit_chi2(n_components, alpha)
    if rule == "empirical":
        return empirical_limit(train, alpha)
    raise QuadfddError(f"t2_limit must be one of {T2_LIMITS}, got {rule!r}")


def spe_limit(rule: str, residual_eigenvalues, alpha: float, train=None) -> float:
    """The SPE limit of one of `SPE_LIMITS`; ``"empirical"`` takes the training statistic `train`."""
    if rule == "jackson-mudholkar":
        return spe_limit_jackson_mudholkar(residual_eigenvalues, alpha)
    if rule == "box":
        return spe_limit_box(residual_eigenvalues, alpha)
    if rule == "empirical":
        return empirical_limit(train, alpha)
    raise QuadfddError(f"spe_limit must be one of {SPE_LIMITS}, got {rule!r}")
