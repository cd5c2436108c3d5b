"""Which samples of a run the pipeline monitors: after the settling time, every n-th, enough of them.

`RunWindow` is a part of `DoubleGranularityFDD`; the secondary variables are computed at the data's
own rate first, so that decimating does not alias the residuals.
"""

from __future__ import annotations

import math

import numpy as np

from quadfdd.core.estimator import Interval, Options, ParamsMixin

#: the logging rate ``decimate="auto"`` monitors at (155 samples = 3.1 s, the paper's group length)
MONITOR_RATE_HZ = 50.0


class RunWindow(ParamsMixin):
    """The monitored samples of every run (training and scoring).

    Parameters
    ----------
    settle : float
        Seconds skipped at the start of every run: the settled window. 0 keeps the paper's procedure
        (faults from the first sample).
    decimate : int or "auto"
        Every `decimate`-th sample is kept, after the secondary variables are computed at the data's
        rate (simulate at the control rate and decimate to the log rate, so the rotor-speed residual is
        not aliased). ``"auto"`` (the default, as ``quadfdd fit``'s): down to `MONITOR_RATE_HZ` from the
        training data's rate (500 Hz data: every 10th sample; 50 Hz data: every sample); the pipeline's
        `decimate_` holds the factor used.
    min_samples : int
        Runs shorter than this (after settling and decimation) are refused.
    """

    _parameter_constraints = {"settle": [Interval(0, None)], "decimate": [Interval(1, None, whole=True),
                                                                          Options("auto")],
                              "min_samples": [Interval(1, None, whole=True)]}

    def __init__(self, settle=0.0, decimate="auto", min_samples=10):
        self.settle = settle
        self.decimate = decimate
        self.min_samples = min_samples

    def factor(self, rate_hz: float) -> int:
        """The decimation factor for data at `rate_hz` (``"auto"``: down to `MONITOR_RATE_HZ`)."""
        if self.decimate != "auto":
            return int(self.decimate)
        return max(1, int(round(rate_hz / MONITOR_RATE_HZ))) if math.isfinite(rate_hz) else 1

    def keep(self, positions: np.ndarray, t: np.ndarray, factor: int) -> np.ndarray:
        """Which rows are monitored: at or after `settle` s, every `factor`-th of its run."""
        return (positions % int(factor) == 0) & (t >= self.settle - 1e-12)

    def samples_needed(self, factor: int) -> str:
        return (f"at least {self.min_samples} samples are needed after skipping {self.settle} s and keeping every "
                f"{factor}-th sample")
