"""Time-indexed healthy mean and spread: monitor deviations from the healthy trajectory.

The rig's runs all start from the same state with the same reference, so their start transient is
deterministic: at sample k of a run every healthy run passes near the same values. Batch process
monitoring (Nomikos & MacGregor 1995, multiway PCA) centres and scales each variable at each time
index by its mean and standard deviation across the training batches, so a known transient is not
an alarm. `TrajectoryCentering` does that for runs of the dataset schema:

    d[k, j] = (x[k, j] - mean_[k, j]) * global_spread_[j] / spread_[k, j]

The deviation keeps the variable's units and overall size (the PCA monitor standardises it again);
`spread_` is the across-run standard deviation at each index, smoothed over `smooth` samples
(15 runs give a noisy per-sample estimate) and floored at `floor` × the global one. Samples past
the trained length use the mean and spread of the trajectory's last `tail` share (the settled part).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import Interval, ParamsMixin
from quadfdd.data.dataset import positions_in_runs, run_order


class TrajectoryCentering(ParamsMixin):
    """Per-sample-index healthy mean and spread of a set of aligned runs.

    Parameters
    ----------
    smooth : int
        Width (samples) of the centred moving average applied to the per-index variance.
    floor : float
        Smallest per-index spread, as a share of the variable's spread over the whole run.
    tail : float
        Share of the trajectory (its end) whose mean and spread serve samples past its length.

    Attributes
    ----------
    columns_ : list of str
    mean_, spread_ : ndarray of shape (n_index, n_columns)
    global_spread_ : ndarray of shape (n_columns,)
    tail_mean_, tail_spread_ : ndarray of shape (n_columns,)
    n_runs_ : int
    """

    _parameter_constraints = {"smooth": [Interval(1, None, whole=True)], "floor": [Interval(0, None)],
                              "tail": [Interval(0, 1, closed="right")]}
    _fitted_attribute = "mean_"
    _fit_hint = "call fit(frame) first"

    def __init__(self, smooth: int = 11, floor: float = 0.25, tail: float = 0.2):
        self.smooth = smooth
        self.floor = floor
        self.tail = tail

    def fit(self, frame: pd.DataFrame) -> TrajectoryCentering:
        """Learn the trajectory of every variable of `frame` (all but its run, time and label columns)
        over its runs (rows in time order per run)."""
        columns = [c for c in frame.columns if c not in (schema.RUN, schema.TIME, *schema.LABEL_COLUMNS)]
        keys = frame[schema.RUN].to_numpy() if schema.RUN in frame.columns else np.zeros(len(frame))
        return self.fit_array(frame[columns].to_numpy(dtype=float), keys, columns)

    def fit_array(self, x: np.ndarray, keys, columns) -> TrajectoryCentering:
        """`fit` on samples `x` (n, len(columns)) whose rows belong to the runs `keys` (n,)."""
        self._validate_params()
        columns = list(columns)
        order, starts, _ = run_order(keys)
        runs = [x[order[a:b]] for a, b in zip(starts[:-1], starts[1:])]
        if len(runs) < 3:
            raise QuadfddError(f"trajectory centering needs at least 3 healthy runs that start alike, got "
                               f"{len(runs)}; use centering='global' for a single run or flight logs")
        n_index = max(len(r) for r in runs)
        stack = np.full((len(runs), n_index, len(columns)), np.nan)
        for i, r in enumerate(runs):
            stack[i, : len(r)] = r
        count = np.sum(np.isfinite(stack[..., 0]), axis=0)
        n_index = int(np.flatnonzero(count >= 3)[-1]) + 1  # indices that at least 3 runs reach
        stack = stack[:, :n_index]
        with np.errstate(all="ignore"):
            mean = np.nanmean(stack, axis=0)
            var = np.nanvar(stack, axis=0, ddof=1)
            sq = np.nanmean((stack - mean) ** 2, axis=(0, 1))
        bad = [c for c, ok in zip(columns, np.isfinite(sq) & np.isfinite(mean).all(axis=0)) if not ok]
        if bad:
            raise QuadfddError(f"the column(s) {', '.join(bad)} hold values too large to scale (their spread "
                               "overflows); fix or drop those rows")
        width = max(int(self.smooth), 1)
        kernel = np.ones(width) / width
        pad = width // 2
        padded = np.pad(var, ((pad, width - 1 - pad), (0, 0)), mode="edge")
        var_s = np.stack([np.convolve(padded[:, j], kernel, mode="valid") for j in range(var.shape[1])], axis=1)
        dev = stack - mean
        global_spread = np.sqrt(np.nanmean(dev**2, axis=(0, 1)))
        global_spread = np.where(global_spread > 0, global_spread, 1.0)
        spread = np.maximum(np.sqrt(var_s), self.floor * global_spread)
        n_tail = max(1, int(round(self.tail * n_index)))
        self.columns_ = columns
        self.mean_, self.spread_, self.global_spread_ = mean, spread, global_spread
        self.tail_mean_ = mean[-n_tail:].mean(axis=0)
        self.tail_spread_ = np.sqrt((spread[-n_tail:] ** 2).mean(axis=0))
        self.n_runs_ = len(runs)
        return self

    def transform(self, frame: pd.DataFrame) -> pd.DataFrame:
        """`frame` with its `columns_` replaced by their deviations from the trajectory (index = position in run)."""
        self._check_fitted()
        out = frame.copy()
        pos = positions_in_runs(frame[schema.RUN].to_numpy()) if schema.RUN in frame else np.arange(len(frame))
        out[self.columns_] = self.transform_array(frame[self.columns_].to_numpy(dtype=float), pos)
        return out

    def transform_array(self, x: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Deviations of samples `x` (n, len(columns_), in that order) at positions `pos` in their runs."""
        self._check_fitted()
        inside = pos < len(self.mean_)
        idx = np.minimum(pos, len(self.mean_) - 1)
        mean = np.where(inside[:, None], self.mean_[idx], self.tail_mean_)
        spread = np.where(inside[:, None], self.spread_[idx], self.tail_spread_)
        return (x - mean) * self.global_spread_ / spread

    # ------------------------------------------------------------------- persistence
    def to_bundle(self) -> tuple[dict, dict]:
        """(meta, arrays) of what `fit` learned (see `quadfdd.core.persist`)."""
        self._check_fitted()
        return ({"smooth": self.smooth, "floor": self.floor, "tail": self.tail, "columns": self.columns_,
                 "n_runs": self.n_runs_},
                {"mean": self.mean_, "spread": self.spread_, "global_spread": self.global_spread_,
                 "tail_mean": self.tail_mean_, "tail_spread": self.tail_spread_})

    @classmethod
    def from_bundle(cls, meta: dict, arrays: dict) -> TrajectoryCentering:
        """Restore from `to_bundle`; every array is checked (shapes, finite, positive spreads)."""
        self = cls(smooth=int(meta["smooth"]), floor=float(meta["floor"]), tail=float(meta["tail"]))
        self.columns_ = [str(c) for c in meta["columns"]]
        self.n_runs_ = int(meta["n_runs"])
        if not (self.smooth >= 1 and np.isfinite(self.floor) and self.floor >= 0 and 0 < self.tail <= 1
                and self.n_runs_ >= 3):
            raise ValueError("trajectory settings out of range")
        k = len(self.columns_)
        mean, spread = np.asarray(arrays["mean"], float), np.asarray(arrays["spread"], float)
        vecs = [np.asarray(arrays[n], float) for n in ("global_spread", "tail_mean", "tail_spread")]
        if mean.ndim != 2 or mean.shape[1] != k or spread.shape != mean.shape or any(v.shape != (k,) for v in vecs):
            raise ValueError("trajectory arrays have inconsistent shapes")
        if not (np.isfinite(mean).all() and np.isfinite(spread).all() and all(np.isfinite(v).all() for v in vecs)):
            raise ValueError("trajectory arrays hold NaN or infinite values")
        if (spread <= 0).any() or (vecs[0] <= 0).any() or (vecs[2] <= 0).any():
            raise ValueError("trajectory spreads must be positive")
        self.mean_, self.spread_ = mean, spread
        self.global_spread_, self.tail_mean_, self.tail_spread_ = vecs
        return self
