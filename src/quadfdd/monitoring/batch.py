"""`RunMeanMonitor`: batch monitoring of each run's mean vector against the training runs' means.

A persistent shift smaller than the sample-to-sample jitter (a weak drive the loop compensates: the
commanded voltage of that motor rises by a fraction of its per-sample spread) leaves per-sample T² and
SPE inside their limits, but the run's mean over its samples moves by many times the spread of the
healthy runs' means. This monitor is Hotelling's T² of a run's mean vector (Nomikos & MacGregor's
batch monitoring reduced to one time-averaged variable per column; Tracy, Young & Mason 1992 for the
limit of a new observation):

    T² = (x̄ − m) S⁻¹ (x̄ − m)ᵀ,   limit A (n−1)(n+1) / (n (n−A)) · F(A, n−A; α)

with m and S the mean and covariance of the n training runs' means. S is taken on its own
subspace: directions whose variance is below `rank_tol` of the total are dropped (the closed loop
holds the sum of the four commanded voltages fixed, so the run means have one direction of no
spread), A is the number kept. On full-rank data every direction is kept and T² is the textbook one.

The signed shift ``(x̄ − m) / s`` (s: the healthy runs' spread of each mean) and the T²
contributions of the paper's Eq. 12 on the run mean explain an alarm.
"""

from __future__ import annotations

import numpy as np

from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import Interval, ParamsMixin
from quadfdd.monitoring.contributions import t2_contributions_kourti_macgregor
from quadfdd.monitoring.limits import f_quantile


class RunMeanMonitor(ParamsMixin):
    """Hotelling T² of run means, with the F limit of a new observation (see the module docstring).

    Parameters
    ----------
    alpha : float
        Confidence of the limit (0.99: a healthy run exceeds it with probability 0.01 under normality).
    rank_tol : float
        Directions of the training means' covariance with variance below this share of the total are
        dropped (a constraint the loop holds, not a variable).

    Attributes
    ----------
    mean_ : ndarray of shape (n_features,)
        Mean of the training runs' means.
    scale_ : ndarray of shape (n_features,)
        Standard deviation (ddof=1) of the training runs' means (1 where it is 0).
    components_ : ndarray of shape (n_components, n_features)
        Kept eigenvectors of the covariance of the scaled training means.
    eigenvalues_ : ndarray of shape (n_components,)
        Their eigenvalues.
    n_runs_ : int
        Training runs.
    t2_limit_ : float
    feature_names_in_ : ndarray of str
    """

    _parameter_constraints = {"alpha": [Interval(0, 1, closed="neither")],
                              "rank_tol": [Interval(0, 1, closed="left")]}
    _fitted_attribute = "t2_limit_"
    _fit_hint = "call fit(training run means) first"

    _fitted_attribute = "t2_limit_"
    _fit_hint = "call fit(training run means) first"

    def __init__(self, alpha=0.99, rank_tol=1e-3):
        self.alpha = alpha
        self.rank_tol = rank_tol

    def fit(self, means, names=None) -> RunMeanMonitor:
        """Fit on the training runs' mean vectors (`means`: shape (n_runs, n_features)). Returns self."""
        self._validate_params()
        x = np.asarray(means, dtype=float)
        if x.ndim != 2 or not np.all(np.isfinite(x)):
            raise QuadfddError("run means must be a finite 2-D array (runs x variables)")
        n, m = x.shape
        self.mean_ = x.mean(axis=0)
        sd = x.std(axis=0, ddof=1) if n > 1 else np.zeros(m)
        self.scale_ = np.where(sd > 0, sd, 1.0)
        z = (x - self.mean_) / self.scale_
        lam, vec = np.linalg.eigh(z.T @ z / max(n - 1, 1))
        order = np.argsort(lam)[::-1]
        lam, vec = lam[order], vec[:, order]
        keep = lam > self.rank_tol * max(lam.sum(), 1e-300)
        a = int(keep.sum())
        if a < 1 or n - a < 1:
            raise QuadfddError(f"a run-level limit needs more training runs than monitored directions: {n} runs, "
                               f"{a} directions")
        self.components_, self.eigenvalues_ = vec[:, keep].T.copy(), lam[keep].copy()
        self.n_components_, self.n_runs_, self.n_features_in_ = a, n, m
        self.t2_limit_ = float(a * (n - 1) * (n + 1) / (n * (n - a)) * f_quantile(self.alpha, a, n - a))
        self.feature_names_in_ = np.asarray([str(c) for c in names] if names is not None
                                            else [f"x{j}" for j in range(m)], dtype=str)
        return self

    def shift(self, means) -> np.ndarray:
        """Signed shift of each mean from the training means, in training runs' standard deviations."""
        self._check_fitted()
        return (np.atleast_2d(np.asarray(means, dtype=float)) - self.mean_) / self.scale_

    def t2(self, means) -> np.ndarray:
        """Hotelling T² of each row of `means` (shape (k, n_features)) -> shape (k,)."""
        t = self.shift(means) @ self.components_.T
        return np.sum(t * t / self.eigenvalues_, axis=1)

    def contributions(self, means) -> np.ndarray:
        """T² contributions of the paper's Eq. 12 (Kourti–MacGregor, positive parts) of each row."""
        return t2_contributions_kourti_macgregor(self.shift(means), self.components_.T, self.eigenvalues_)

    def to_bundle(self) -> tuple[dict, dict]:
        """(meta, arrays) of the fitted monitor."""
        self._check_fitted()
        meta = {"params": self.get_params(), "n_runs": int(self.n_runs_), "t2_limit": float(self.t2_limit_),
                "feature_names": [str(c) for c in self.feature_names_in_]}
        return meta, {"mean": self.mean_, "scale": self.scale_, "components": self.components_,
                      "eigenvalues": self.eigenvalues_}

    @classmethod
    def from_bundle(cls, meta: dict, arrays: dict) -> RunMeanMonitor:
        """Rebuild from `to_bundle` output, every value checked."""
        try:
            self = cls(**meta["params"])
            self._validate_params()
            names = [str(c) for c in meta["feature_names"]]
            m = len(names)
            self.mean_, self.scale_ = np.asarray(arrays["mean"], float), np.asarray(arrays["scale"], float)
            self.components_ = np.asarray(arrays["components"], float)
            self.eigenvalues_ = np.asarray(arrays["eigenvalues"], float)
            self.n_runs_, self.t2_limit_ = int(meta["n_runs"]), float(meta["t2_limit"])
            a = self.eigenvalues_.shape[0] if self.eigenvalues_.ndim == 1 else -1
            ok = (self.mean_.shape == (m,) and self.scale_.shape == (m,) and self.components_.shape == (a, m)
                  and 1 <= a < self.n_runs_ and np.isfinite(self.t2_limit_) and self.t2_limit_ > 0
                  and np.all(self.scale_ > 0) and np.all(self.eigenvalues_ > 0)
                  and all(np.all(np.isfinite(v)) for v in (self.mean_, self.scale_, self.components_,
                                                           self.eigenvalues_)))
        except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
            raise QuadfddError(f"incomplete run-level monitor data ({exc!r})") from None
        if not ok:
            raise QuadfddError("corrupt run-level monitor data: shapes or values fit could not have produced")
        self.n_components_, self.n_features_in_ = a, m
        self.feature_names_in_ = np.asarray(names, dtype=str)
        return self
