"""TSFI: a Takagi–Sugeno fuzzy model, local affine models blended by fuzzy memberships.

Structure (first-order TS model with a grid partition):

- every partitioned input gets `n_mfs` membership functions with centres evenly spaced over its
  range in the data (or the `ranges` given): triangles that sum to one and stay at 1 beyond the
  outer centres (shoulders), or Gaussians that cross at 0.5 between neighbours;
- one rule per combination of sets, firing ``w_r(x) = Π_i μ_i,r(x_i)`` (``conjunction="product"``)
  or ``min_i`` (``"min"``), normalised ``β_r = w_r / Σ w``;
- each rule's consequent is affine in all inputs, ``y_r = a_r · x + b_r``, and the model is
  ``y = Σ_r β_r y_r``. Because the β are fixed once the partition is, the consequents enter
  linearly and are fitted by one global least-squares problem.

With triangles and product conjunction the β are multilinear interpolation weights, so the model
represents a product ``x1·x2`` exactly with 2 sets per input.
"""

from __future__ import annotations

import itertools

import numpy as np

from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import Instance, Interval, Options
from quadfdd.model._checks import as_float_array, as_samples, as_target
from quadfdd.model.hybrid.linearizers.base import StaticLinearizer

#: Gaussian width that makes neighbouring sets cross at membership 0.5
_HALF_CROSSING = 1.0 / (2.0 * np.sqrt(2.0 * np.log(2.0)))


class TSFI(StaticLinearizer):
    """Takagi–Sugeno fuzzy model with a grid partition and least-squares affine consequents.

    Parameters
    ----------
    n_mfs : int or sequence of int
        Membership functions per partitioned input (at least 2).
    mf : {"triangular", "gaussian"}
        Shape of the membership functions.
    partition : sequence of int, optional
        Indices of the inputs to partition (the premise variables); all inputs by default.
        Consequents always use all inputs.
    conjunction : {"product", "min"}
        T-norm combining the memberships of a rule.
    ranges : array-like of shape (n_partitioned, 2), optional
        (low, high) of each partitioned input's sets; the data's range by default.

    Attributes
    ----------
    partition_ : ndarray of int, shape (n_partitioned,)
    n_mfs_ : ndarray of int, shape (n_partitioned,)
    centers_ : ndarray of shape (sum(n_mfs_),)
        Centres of the sets, input after input.
    rules_ : ndarray of int, shape (n_rules, n_partitioned)
        Set index of every partitioned input in every rule.
    consequents_ : ndarray of shape (n_rules, n_outputs, n_features + 1)
        Each rule's affine consequent, intercept first.
    rank_ : int
        Rank of the least-squares problem; below ``n_rules * (n_features + 1)`` some rule has too
        little data (the minimum-norm consequents are returned).
    n_features_in_ : int
    n_outputs_ : int
    """

    method = "TSFI"
    _saved_params = ("n_mfs", "mf", "partition", "conjunction", "ranges")
    _fitted_arrays = ("consequents_", "partition_", "n_mfs_", "centers_", "rules_")
    _fitted_scalars = StaticLinearizer._fitted_scalars + ("rank_",)
    _parameter_constraints = {"n_mfs": [Interval(2, None, whole=True), Instance(tuple), Instance(list)],
                              "mf": [Options("triangular", "gaussian")], "partition": [None, Instance(tuple), Instance(list)],
                              "conjunction": [Options("product", "min")]}

    def __init__(self, n_mfs=2, mf="triangular", partition=None, conjunction="product", ranges=None):
        self.n_mfs = n_mfs
        self.mf = mf
        self.partition = partition
        self.conjunction = conjunction
        self.ranges = ranges

    def fit(self, inputs, target) -> TSFI:
        """Place the sets over the data and fit all consequents by global least squares.

        Parameters
        ----------
        inputs : array-like of shape (n_samples, n_features)
        target : array-like of shape (n_samples,) or (n_samples, n_outputs)

        Returns
        -------
        self
        """
        x = as_samples("inputs", inputs)
        y = as_target("target", target, x.shape[0])
        self._validate_params()
        part = self._partition(x.shape[1])
        n_mfs = self._n_mfs(len(part))
        lo, hi = self._ranges(x[:, part], part)
        self.partition_ = part
        self.n_mfs_ = n_mfs
        self.centers_ = np.concatenate([np.linspace(a, b, n) for a, b, n in zip(lo, hi, n_mfs)])
        self.rules_ = np.array(list(itertools.product(*(range(n) for n in n_mfs))), dtype=int)
        design = self._design(x)
        n_params = design.shape[1]
        if x.shape[0] < n_params:
            raise QuadfddError(
                f"TSFI with {len(self.rules_)} rules and {x.shape[1]} inputs has {n_params} consequent "
                f"parameters but only {x.shape[0]} samples; use fewer sets or partition fewer inputs"
            )
        theta, _, rank, _ = np.linalg.lstsq(design, y, rcond=None)
        self._record_shapes(x, np.asarray(target))
        self.rank_ = int(rank)
        n_rules, n_cols = len(self.rules_), x.shape[1] + 1
        self.consequents_ = theta.reshape(n_rules, n_cols, y.shape[1]).transpose(0, 2, 1)
        return self

    def predict(self, inputs) -> np.ndarray:
        """The blended local models' value.

        Parameters
        ----------
        inputs : array-like of shape (n_samples, n_features)

        Returns
        -------
        ndarray of shape (n_samples,) or (n_samples, n_outputs)
        """
        self._check_fitted()
        return self._shape_output(self._predict_2d(as_samples("inputs", inputs, n_features=self.n_features_in_)))

    def firing_strengths(self, inputs) -> np.ndarray:
        """Normalised rule firing strengths β, shape (n_samples, n_rules); rows sum to 1."""
        self._check_fitted()
        return self._beta(as_samples("inputs", inputs, n_features=self.n_features_in_))

    # -- internals --------------------------------------------------------------------------------

    def _predict_2d(self, inputs: np.ndarray) -> np.ndarray:
        n_rules, n_out, n_cols = self.consequents_.shape
        theta = self.consequents_.transpose(0, 2, 1).reshape(n_rules * n_cols, n_out)
        return self._design(inputs) @ theta

    def _design(self, x: np.ndarray) -> np.ndarray:
        """Regressors β_r(x)·[1, x], shape (n_samples, n_rules * (n_features + 1))."""
        beta = self._beta(x)
        ext = np.hstack([np.ones((x.shape[0], 1)), x])
        return (beta[:, :, None] * ext[:, None, :]).reshape(x.shape[0], -1)

    def _beta(self, x: np.ndarray) -> np.ndarray:
        mu = self._memberships(x)
        # (n_samples, n_rules, n_partitioned): membership of each input in each rule's set
        per_rule = np.stack([mu[i][:, self.rules_[:, i]] for i in range(len(mu))], axis=-1)
        w = per_rule.prod(axis=-1) if self.conjunction == "product" else per_rule.min(axis=-1)
        total = w.sum(axis=1, keepdims=True)
        if np.any(total <= 0):
            raise QuadfddError(
                "some inputs lie so far outside the fuzzy partition that no rule fires; keep the "
                "inputs near the training range or use triangular sets (which extend flat beyond it)"
            )
        return w / total

    def _memberships(self, x: np.ndarray) -> list[np.ndarray]:
        """Per partitioned input, memberships of shape (n_samples, n_mfs)."""
        out = []
        for xi, centers in zip(x[:, self.partition_].T, np.split(self.centers_, np.cumsum(self.n_mfs_)[:-1])):
            if self.mf == "triangular":
                # np.interp of a unit vector is the hat function, clamped flat beyond the ends
                out.append(np.stack([np.interp(xi, centers, e) for e in np.eye(len(centers))], axis=1))
            else:
                sigma = (centers[1] - centers[0]) * _HALF_CROSSING
                out.append(np.exp(-0.5 * ((xi[:, None] - centers[None, :]) / sigma) ** 2))
        return out

    def _partition(self, n_features: int) -> np.ndarray:
        if self.partition is None:
            return np.arange(n_features)
        part = np.atleast_1d(np.asarray(self.partition))
        if part.size == 0 or not np.issubdtype(part.dtype, np.integer) or np.any((part < 0) | (part >= n_features)) \
                or len(set(part.tolist())) != part.size:
            raise QuadfddError(
                f"partition must list distinct input indices in 0..{n_features - 1}, got {self.partition!r}")
        return part.astype(int)

    def _n_mfs(self, n_part: int) -> np.ndarray:
        n = np.broadcast_to(np.asarray(self.n_mfs), (n_part,)) if np.ndim(self.n_mfs) == 0 else np.asarray(self.n_mfs)
        if n.shape != (n_part,) or not np.issubdtype(n.dtype, np.integer) or np.any(n < 2):
            raise QuadfddError(f"n_mfs must be an integer >= 2 or one per partitioned input, got {self.n_mfs!r}")
        return n.astype(int)

    def _ranges(self, xp: np.ndarray, part: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.ranges is None:
            lo, hi = xp.min(axis=0), xp.max(axis=0)
        else:
            r = as_float_array("ranges", self.ranges, ndim=2)
            if r.shape != (xp.shape[1], 2):
                raise QuadfddError(f"ranges must have shape ({xp.shape[1]}, 2), got {r.shape}")
            lo, hi = r[:, 0], r[:, 1]
        flat = np.flatnonzero(~(hi > lo))
        if flat.size:
            raise QuadfddError(
                f"partitioned input(s) {part[flat].tolist()} have an empty range (constant in the "
                "data or low >= high); leave them out of `partition` or give `ranges`"
            )
        return lo, hi
