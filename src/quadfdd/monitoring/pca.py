"""`PCAMonitor`: PCA-based process monitoring with T², SPE, control limits and contributions.

The paper's Eq. 7–13: fit on healthy data scaled to zero mean and unit variance, keep
A principal components, and score new samples by Hotelling's T² in the model subspace and the
squared prediction error (SPE, Q) in the residual subspace. Nothing learned in `fit` is ever
re-estimated from the samples being scored.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from quadfdd.core.errors import DataError, QuadfddError
from quadfdd.core.estimator import Interval, Options, ParamsMixin
from quadfdd.core.persist import Saved
from quadfdd.core.schema import unit_of
from quadfdd.monitoring import contributions as _contrib
from quadfdd.monitoring import kernels as _kernels
from quadfdd.monitoring import limits as _limits
from quadfdd.monitoring import pca_bundle
from quadfdd.monitoring._input import as_matrix, check_finite, column_names
from quadfdd.monitoring.components import choose_n_components, principal_axes
from quadfdd.monitoring.contributions import CONTRIBUTIONS, METHODS, STATISTICS

_ROWS_PER_CHUNK = 1 << 13  # keeps temporaries in cache-sized blocks for long inputs
_F64 = np.dtype(np.float64)  # native float64: the dtype object of every such array


_ONE: list = [None]  # the score_one kernel for a packed model (compiled when numba is installed), found once


def _find_one():
    """`kernels.score_one_packed`'s compiled kernel (or its numpy form), kept for the next calls."""
    compiled = _kernels.numba_kernels()
    _ONE[0] = compiled.score_one_packed if compiled is not None else _kernels.score_one_packed
    return _ONE[0]


class PCAMonitor(ParamsMixin, Saved):
    """PCA monitor of T² and SPE with control limits and variable contributions.

    Parameters
    ----------
    n_components : int, float or "pa", default 0.90
        Principal components kept: an int keeps that many; a float in (0, 1) keeps the fewest
        explaining at least that share of variance (cumulative percent variance; 0.90 avoids the
        knife-edge 0.85, `docs/design-notes.md` § Where the paper is silent); ``"pa"`` uses Horn's
        parallel analysis seeded by `random_state`.
    alpha : float, default 0.99
        Confidence level of both control limits.
    t2_limit : {"f", "f-paper", "chi2", "empirical"}, default "f"
        "f": new-observation form A(n²−1)/(n(n−A))·F (`limits.t2_limit_f`); "f-paper": the
        paper's A(n−1)/(n−A)·F; "chi2": χ²_A; "empirical": the α quantile of training T².
    spe_limit : {"jackson-mudholkar", "box", "empirical"}, default "jackson-mudholkar"
        Jackson–Mudholkar (paper Eq. 11), Box's g·χ²_h, or the α quantile of training SPE.
    random_state : None, int or numpy.random.Generator
        Seed of parallel analysis (only used with ``n_components="pa"``).
    pa_iter : int, default 100
        Number of simulated data sets in parallel analysis.
    pa_quantile : float or None, default None
        None compares with the mean random eigenvalue (Horn); e.g. 0.95 with that quantile.

    Attributes
    ----------
    mean_ : ndarray of shape (n_features,)
        Training mean of each variable.
    scale_ : ndarray of shape (n_features,)
        Training standard deviation of each variable (ddof=1).
    components_ : ndarray of shape (n_components_, n_features)
        Retained loadings, one row per component (P transposed), sign-fixed so that the largest
        absolute entry of each row is positive.
    eigenvalues_ : ndarray of shape (n_features,)
        All eigenvalues of the training correlation matrix (covariance of the scaled data with
        divisor n − 1), decreasing; the first `n_components_` are retained, the rest feed the SPE
        limit.
    explained_variance_ratio_ : ndarray of shape (n_components_,)
        Share of the total variance of each retained component.
    n_components_ : int
        A, the number of retained components.
    t2_limit_, spe_limit_ : float
        Control limits at level `alpha`.
    n_samples_fit_, n_features_in_ : int
        n and m of the training data.
    feature_names_in_ : ndarray of shape (n_features,) of str
        Variable names, when fitted on a DataFrame with string column names.
    units_ : list of str
        Unit of each variable ("" when unknown).

    Examples
    --------
    >>> import numpy as np
    >>> from quadfdd.monitoring import PCAMonitor
    >>> X = np.random.default_rng(0).standard_normal((200, 4)) @ np.diag([3, 2, 1, 0.5])
    >>> monitor = PCAMonitor(n_components=2).fit(X)
    >>> monitor.alarms(X[:3]).columns.tolist()
    ['T2', 'SPE', 't2', 'spe', 'any']
    """

    _parameter_constraints = {
        "n_components": [Interval(1, None, whole=True), Interval(0, 1, closed="neither"), Options("pa")],
        "alpha": [Interval(0, 1, closed="neither")],
        "t2_limit": [Options(*_limits.T2_LIMITS)], "spe_limit": [Options(*_limits.SPE_LIMITS)],
        "pa_iter": [Interval(1, None, whole=True)], "pa_quantile": [None, Interval(0, 1, closed="neither")]}

    _fitted_attribute = "components_"
    _fit_hint = "call fit(X) on healthy data (or PCAMonitor.load(path)) first"

    def __init__(self, n_components=0.90, alpha=0.99, t2_limit="f", spe_limit="jackson-mudholkar",
                 random_state=None, pa_iter=100, pa_quantile=None):
        self.n_components = n_components
        self.alpha = alpha
        self.t2_limit = t2_limit
        self.spe_limit = spe_limit
        self.random_state = random_state
        self.pa_iter = pa_iter
        self.pa_quantile = pa_quantile

    # ----------------------------------------------------------------- estimator contract
    # get_params / set_params: `quadfdd.core.estimator.ParamsMixin`, from the constructor's signature

    def __sklearn_tags__(self):
        """scikit-learn's description of this estimator: an unsupervised transformer (scores) and outlier scorer.

        scikit-learn asks for it only when it is installed, so it is imported here and the package
        does not depend on it (it is in the ``test`` extra, where `check_estimator` runs).
        """
        from sklearn.utils import InputTags, Tags, TargetTags, TransformerTags

        return Tags(estimator_type=None, target_tags=TargetTags(required=False),
                    transformer_tags=TransformerTags(), input_tags=InputTags(allow_nan=False))

    # ------------------------------------------------------------------------ fitting
    def fit(self, X, y=None, units: dict[str, str] | None = None) -> PCAMonitor:
        """Learn scaling, loadings and control limits from healthy data.

        Parameters
        ----------
        X : DataFrame or array-like of shape (n_samples, n_features)
            Healthy training samples, more samples than variables, no constant column. A
            DataFrame with string column names sets `feature_names_in_`.
        y : ignored
        units : dict of str to str, optional
            Units of named variables, overriding those the dataset schema knows.

        Returns
        -------
        self
        """
        self._validate_params()
        names = column_names(X)
        data = as_matrix(X, names, what="training data")
        n, m = data.shape
        if n <= m:
            raise DataError(
                f"training data need more samples than variables: got {n} samples of {m} "
                "variables; collect more healthy data or monitor fewer variables")
        with np.errstate(over="ignore", invalid="ignore"):
            mean = data.mean(axis=0)
            scale = data.std(axis=0, ddof=1)
        huge = np.flatnonzero(~(np.isfinite(mean) & np.isfinite(scale)))
        if huge.size:
            labels = [names[j] if names else str(j) for j in huge]
            raise QuadfddError(f"training column(s) {labels} hold values too large to scale (their mean or "
                               "standard deviation overflows); drop the corrupt samples or rescale the units")
        constant = np.flatnonzero(scale <= 1e-12 * np.abs(mean))
        if constant.size:
            labels = [names[j] if names else str(j) for j in constant]
            raise QuadfddError(f"training column(s) {labels} are constant; PCA on scaled data "
                               "cannot use them: drop them from the monitored variables")
        z = (data - mean) / scale
        eigenvalues, vectors = principal_axes(z)
        a = choose_n_components(self.n_components, eigenvalues, n, self.pa_iter, self.pa_quantile, self.random_state)
        if eigenvalues[a - 1] <= 1e-10 * eigenvalues[0]:
            rank = int(np.sum(eigenvalues > 1e-10 * eigenvalues[0]))
            raise QuadfddError(
                f"the training data span only {rank} independent directions but {a} components "
                f"were asked for; use n_components <= {rank} or drop collinear variables")

        self.mean_, self.scale_ = mean, scale
        self.eigenvalues_ = eigenvalues
        self.components_ = np.ascontiguousarray(vectors[:, :a].T)
        self.n_components_ = a
        self.n_samples_fit_, self.n_features_in_ = n, m
        if names is not None:
            self.feature_names_in_ = np.asarray(names, dtype=str)
        elif hasattr(self, "feature_names_in_"):
            del self.feature_names_in_
        self.units_ = [(units or {}).get(c, unit_of(c)) for c in names] if names else [""] * m
        self._prepare()
        t2_train, spe_train = self._statistics(z) if "empirical" in (
            self.t2_limit, self.spe_limit) else (None, None)
        self.t2_limit_ = _limits.t2_limit(self.t2_limit, a, n, self.alpha, t2_train)
        self.spe_limit_ = _limits.spe_limit(self.spe_limit, eigenvalues[a:], self.alpha, spe_train)
        return self

    # --------------------------------------------------------------------- statistics
    def scores(self, X) -> np.ndarray:
        """Scores t = z P of samples in the model subspace.

        Parameters
        ----------
        X : DataFrame or array-like of shape (n, n_features)

        Returns
        -------
        ndarray of shape (n, n_components_)
        """
        return self._scaled(X) @ self._loadings

    def transform(self, X) -> np.ndarray:
        """The scores of `scores` under scikit-learn's name (what `sklearn.decomposition.PCA` returns).

        Returns
        -------
        ndarray of shape (n, n_components_)
        """
        return self.scores(X)

    def fit_transform(self, X, y=None, **fit_params) -> np.ndarray:
        """`fit` then `transform` on the same samples."""
        return self.fit(X, y, **fit_params).transform(X)

    def t2(self, X) -> np.ndarray:
        """Hotelling's T² = Σ_a t_a² / λ_a of each sample (paper Eq. 10).

        Parameters
        ----------
        X : DataFrame or array-like of shape (n, n_features)

        Returns
        -------
        ndarray of shape (n,)
        """
        return self.statistics(X)[0]

    def spe(self, X) -> np.ndarray:
        """Squared prediction error SPE = ‖z (I − P Pᵀ)‖² of each sample (paper Eq. 10).

        Parameters
        ----------
        X : DataFrame or array-like of shape (n, n_features)

        Returns
        -------
        ndarray of shape (n,)
        """
        return self.statistics(X)[1]

    def score_samples(self, X) -> np.ndarray:
        """How normal each sample is, higher is more normal: −max(T²/T²_lim, SPE/SPE_lim).

        The scikit-learn outlier-detector convention (`IsolationForest.score_samples`); a sample is
        over a limit exactly when its score is below −1. With all components kept (no residual
        space) only T² counts.
        """
        t2, spe = self.statistics(X)
        return -_limits.limit_ratio(t2, spe, self.t2_limit_, self.spe_limit_)

    def decision_function(self, X) -> np.ndarray:
        """`score_samples` + 1: negative exactly where T² or SPE is over its limit (an alarm)."""
        return self.score_samples(X) + 1.0

    def statistics(self, X) -> tuple[np.ndarray, np.ndarray]:
        """T² and SPE of each sample in one pass.

        Parameters
        ----------
        X : DataFrame or array-like of shape (n, n_features)

        Returns
        -------
        t2, spe : ndarray of shape (n,)
        """
        x = self._raw(X)
        t2, spe, _, _ = _kernels.fused(x, self._mean, self._inv_scale, self._loadings_t, self._inv_eigenvalues,
                                       self._has_residual, orthonormal=self._orthonormal)
        self._check_outputs(x, t2, spe)
        return t2, spe

    def ordered_statistics(self, X) -> tuple[np.ndarray, np.ndarray]:
        """T² and SPE as `statistics`, each sum in its terms' order (`kernels.ordered_numpy`): bit for bit a loop's."""
        x = self._raw(X)
        t2, spe = _kernels.ordered_numpy(x, self._mean, self._inv_scale, self._loadings_t, self._inv_eigenvalues,
                                         self._has_residual)
        self._check_outputs(x, t2, spe)
        return t2, spe

    def alarms(self, X) -> pd.DataFrame:
        """The statistics and which samples exceed their control limits.

        Parameters
        ----------
        X : DataFrame or array-like of shape (n, n_features)

        Returns
        -------
        DataFrame of shape (n, 5)
            Columns ``T2`` and ``SPE`` (float statistics) and ``t2``, ``spe``, ``any`` (bool:
            T² > t2_limit_, SPE > spe_limit_, either). Index of `X` when it is a DataFrame;
            ``attrs`` holds the limits.
        """
        t2, spe = self.statistics(X)
        t2_alarm, spe_alarm = t2 > self.t2_limit_, spe > self.spe_limit_
        frame = pd.DataFrame({"T2": t2, "SPE": spe, "t2": t2_alarm, "spe": spe_alarm,
                              "any": t2_alarm | spe_alarm}, index=_index_of(X))
        frame.attrs.update(t2_limit=self.t2_limit_, spe_limit=self.spe_limit_, alpha=self.alpha)
        return frame

    def score_one(self, x) -> tuple[float, float]:
        """T² and SPE of one sample, for online use: O(m·A), no refitting, no pandas.

        Parameters
        ----------
        x : array-like of shape (n_features,) or Series indexed by variable name

        Returns
        -------
        t2, spe : float
        """
        if type(x) is np.ndarray and x.dtype is _F64:
            try:  # the fast path of a float sample (the live monitor's): one compiled call
                if x.shape == self._one_shape:
                    t2, spe = (_ONE[0] or _find_one())(x, self._packed, self.n_components_)
                    if not math.isfinite(t2 + spe):  # (a sum of finite values is finite unless both are huge)
                        check_finite(x[None, :], self._names, "the sample")
                    return t2, spe
            except AttributeError:
                self._check_fitted()
                raise
        if isinstance(x, pd.Series) and getattr(self, "feature_names_in_", None) is not None:
            x = self._series_values(x)
        try:
            mean = self._mean
        except AttributeError:
            self._check_fitted()
            raise
        try:
            x = np.asarray(x, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise QuadfddError(f"score_one takes one numeric sample ({exc})") from exc
        if x.shape != mean.shape:
            raise QuadfddError(f"score_one takes one sample of {self._m} variables, got shape "
                               f"{x.shape}")
        z = (x - mean) * self._inv_scale
        t = self._loadings_t @ z
        t2 = float((t * t) @ self._inv_eigenvalues)
        e = z - t @ self._loadings_t
        spe = float(e @ e) if self._has_residual else 0.0
        if not (math.isfinite(t2) and math.isfinite(spe)):
            check_finite(x[None, :], self._names, "the sample")
        return t2, spe

    # ---------------------------------------------------------------------- diagnosis
    def contributions(self, X, statistic: str = "t2", method: str = "paper") -> pd.DataFrame:
        """Contribution of each variable to T² or SPE, per sample.

        Parameters
        ----------
        X : DataFrame or array-like of shape (n, n_features)
        statistic : {"t2", "spe"}
        method : {"paper", "complete", "rbc"}
            "paper": for T², the paper's Eq. 12 in the Kourti–MacGregor form (per-component
            contributions (t_a/λ_a) p_ja z_j, positive parts, summed over components); for SPE,
            the paper's Eq. 13, sign(e_j) e_j² / SPE (signed shares). "complete": complete
            decomposition, summing to the statistic. "rbc": reconstruction-based contributions
            (Alcala & Qin 2009). See `quadfdd.monitoring.contributions`.

        Returns
        -------
        DataFrame of shape (n, n_features)
            Columns are the variable names (positions when fitted without names).
        """
        values = self.contribution_values(X, statistic, method)
        columns = self._names if self._names is not None else range(self._m)
        return pd.DataFrame(values, columns=columns, index=_index_of(X))

    def contribution_values(self, X, statistic: str = "t2", method: str = "paper") -> np.ndarray:
        """`contributions` as an array of shape (n, n_features), the variables in the monitor's order."""
        key = (statistic, method)
        if key not in CONTRIBUTIONS:
            raise QuadfddError(f"unknown contribution {statistic=!r}, {method=!r}: statistic is one "
                               f"of {STATISTICS}, method one of {METHODS}")
        if method == "rbc" and (statistic == "t2" or self._has_residual):
            x = self._raw(X)
            weight = _kernels.rbc_weights(self._loadings_t, self._inv_eigenvalues, statistic)
            _, _, c_t2, c_spe = _kernels.fused(
                x, self._mean, self._inv_scale, self._loadings_t, self._inv_eigenvalues, self._has_residual,
                statistics=False, **{f"rbc_weight_{statistic}": weight})
            values = c_t2 if statistic == "t2" else c_spe
            self._check_outputs(x, values)
            return values
        z = self._scaled(X)
        if statistic == "spe" and not self._has_residual:
            values = np.zeros_like(z)  # no residual subspace: SPE is identically zero
        else:
            function, values = CONTRIBUTIONS[key], np.empty_like(z)
            for start in range(0, z.shape[0], _ROWS_PER_CHUNK):
                rows = slice(start, start + _ROWS_PER_CHUNK)
                values[rows] = function(z[rows], self._loadings, self._eigenvalues_kept)
        return values

    def mean_abs_contributions(self, X, statistic: str = "t2", method: str = "paper") -> dict:
        """Variable -> mean |contribution| over the rows of `X` (``contributions(...).abs().mean()`` as a dict,
        the same numbers without a frame: pandas sums each column's values in one contiguous pass)."""
        values = np.abs(self.contribution_values(X, statistic, method))
        columns = self._names if self._names is not None else range(self._m)
        if not len(values) or np.isnan(values).any():  # pandas' NaN-skipping mean, as it computes it
            return {k: float(v) for k, v in pd.DataFrame(values, columns=columns).mean().items()}
        return dict(zip(columns, (np.ascontiguousarray(values.T).sum(axis=1) / len(values)).tolist()))

    group_contributions = staticmethod(_contrib.group_contributions)

    # -------------------------------------------------------------------- persistence
    BUNDLE_KIND = "pca-monitor"

    def to_bundle(self) -> tuple[dict, dict]:
        """The fitted monitor as (meta: JSON-able dict, arrays: dict of ndarray); `from_bundle` reverses it.

        `save` writes it to a file; a pipeline holding several monitors nests each one's
        (`quadfdd.core.persist.nest`).
        """
        self._check_fitted()
        return pca_bundle.to_bundle(self)

    @classmethod
    def from_bundle(cls, meta: dict, arrays: dict) -> PCAMonitor:
        """Rebuild a fitted monitor from `to_bundle` output (no refitting), every value checked."""
        try:
            monitor = cls(**meta["params"])
            monitor._validate_params()
            pca_bundle.set_fitted(monitor, meta, arrays)
        except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
            raise QuadfddError(f"incomplete or inconsistent PCA monitor data ({exc!r}); "
                               "save the monitor again") from exc
        monitor._prepare()
        return monitor

    # -------------------------------------------------------------------- internals
    def _prepare(self) -> None:
        """Precompute what scoring needs, so each call does only the matrix products."""
        self._mean = np.ascontiguousarray(self.mean_, dtype=np.float64)
        self._inv_scale = 1.0 / self.scale_
        self._loadings_t = self.components_
        self._loadings = np.ascontiguousarray(self.components_.T)
        self._eigenvalues_kept = np.ascontiguousarray(self.eigenvalues_[: self.n_components_])
        self._inv_eigenvalues = 1.0 / self._eigenvalues_kept
        self._m = self.n_features_in_
        self._one_shape = (self._m,)
        self._packed = _kernels.pack_one(self._mean, self._inv_scale, self._loadings, self._inv_eigenvalues)
        self._has_residual = self.n_components_ < self._m
        gram = self.components_ @ self.components_.T  # eigenvectors: the identity, to rounding
        self._orthonormal = bool(np.abs(gram - np.eye(len(gram))).max() <= 1e-12)
        self._names = None if getattr(self, "feature_names_in_", None) is None else [
            str(c) for c in self.feature_names_in_]
        self.explained_variance_ratio_ = self._eigenvalues_kept / self.eigenvalues_.sum()

    def _raw(self, X) -> np.ndarray:
        """The samples as a float matrix, not yet checked finite (see `_check_outputs`)."""
        self._check_fitted()
        return as_matrix(X, self._names, self._m, finite=False)

    def _check_outputs(self, x: np.ndarray, *outputs) -> None:
        """Every output of a non-finite sample is non-finite: one check of the outputs replaces a
        pass over the inputs, and a NaN or inf input ends in the message naming its columns."""
        if not all(np.isfinite(out.sum()) for out in outputs):
            check_finite(x, self._names, "X")

    def _scaled(self, X) -> np.ndarray:
        self._check_fitted()
        # a new array: as_matrix may return the caller's own array, which must stay untouched
        z = np.subtract(as_matrix(X, self._names, self._m), self._mean)
        z *= self._inv_scale
        return z

    def _statistics(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = z.shape[0]
        t2, spe = np.empty(n), np.zeros(n)
        for start in range(0, n, _ROWS_PER_CHUNK):
            block = z[start:start + _ROWS_PER_CHUNK]
            t = block @ self._loadings
            t2[start:start + block.shape[0]] = (t * t) @ self._inv_eigenvalues
            if self._has_residual:
                e = block - t @ self._loadings_t
                spe[start:start + block.shape[0]] = np.einsum("ij,ij->i", e, e)
        return t2, spe

    def _series_values(self, x: pd.Series) -> np.ndarray:
        missing = [c for c in self._names if c not in x.index]
        if missing:
            raise QuadfddError(f"the sample lacks the variable(s) {missing}; expected {self._names}")
        return x[self._names].to_numpy(dtype=np.float64)




def _index_of(X):
    return X.index if isinstance(X, pd.DataFrame) else None
