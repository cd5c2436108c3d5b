"""When a run alarms: a persistent stretch over the limits, or a slow mean over its own limit.

`AlarmRule` is a part of `DoubleGranularityFDD` (the verdict rule): the fast rule is `persistence`
consecutive samples over a limit; the slow rule, with `slow_s`, the trailing mean over `slow_s`
seconds of the detection stage's max(T²/limit, SPE/limit), against a limit the calibrator sets on
held-out healthy data. Both rules, and the flight scorer's, are those of `quadfdd.fdd.rules`.
"""

from __future__ import annotations

import numpy as np

from quadfdd.core.estimator import LONGEST_WINDOW_S, Interval, ParamsMixin
from quadfdd.data.dataset import sample_period
from quadfdd.fdd.result import StageResult
from quadfdd.fdd.rules import RuleLimits, trailing_mean, window_samples


class AlarmRule(ParamsMixin):
    """The run-level alarm of a stage.

    Parameters
    ----------
    persistence : int
        A stage alarms on a run when this many consecutive samples exceed a limit.
    slow_s : float or None
        A second, slow detection: the trailing mean over `slow_s` seconds of the detection stage's
        max(T²/limit, SPE/limit) against the α-limits, with its own limit calibrated to the same
        budget on the same held-out groups (each group's largest trailing mean). It catches a small
        persistent shift (a cut propeller in hover) that the fast rule, calibrated against gusts, lets
        pass. None (default): the fast rule alone, as in the paper. Needs a calibrated budget.
    persistence_s : float or None
        The persistence in seconds instead, for data whose rate is known only at fit (flight logs:
        `FlightFDD` turns it into samples at the training logs' rate, `at_rate`); None (default):
        `persistence` samples. `DoubleGranularityFDD` takes the rule in samples.
    """

    #: a rule of more consecutive samples than this (over an hour at 222 Hz) is no rule a fit makes: its
    #: buffers would be sized by it (a persistence of 1e9 asked for 7.8 GB)
    MAX_PERSISTENCE = 1_000_000
    _parameter_constraints = {"persistence": [Interval(1, MAX_PERSISTENCE, whole=True)],
                              "slow_s": [None, Interval(0, LONGEST_WINDOW_S, closed="right")],
                              "persistence_s": [None, Interval(0, LONGEST_WINDOW_S, closed="right")]}

    def __init__(self, persistence=3, slow_s=None, persistence_s=None):
        self.persistence = persistence
        self.slow_s = slow_s
        self.persistence_s = persistence_s

    def at_rate(self, rate_hz: float) -> AlarmRule:
        """This rule with `persistence_s` turned into samples at `rate_hz` (at least 2): a rule in samples
        would mean 13 ms at 227 Hz and 150 ms at 20 Hz. Without `persistence_s`, the same rule."""
        persistence = int(self.persistence) if self.persistence_s is None else max(
            2, int(round(float(self.persistence_s) * rate_hz)))
        return AlarmRule(persistence=persistence, slow_s=self.slow_s)

    def slow_window(self, frame) -> int | None:
        """`slow_s` in samples of `frame` (None without a slow window)."""
        if self.slow_s is None or len(frame) < 2:
            return None
        return window_samples(self.slow_s, sample_period(frame) or float("nan"))

    def slow_detection(self, det: StageResult, run, calibration: dict) -> int | None:
        """Attach the slow mean to the detection result; the sample where it first exceeds its limit."""
        limit, window = calibration.get("slow_limit"), self.slow_window(run)
        if limit is None or window is None or window > len(run):
            return None
        # the slow mean is against the α-limits (the detection stage is scored at the fast rule's)
        ratio = RuleLimits.from_calibration(calibration).alpha_ratio(det)
        det.slow, det.slow_limit = trailing_mean(ratio, window).tolist(), float(limit)
        hit = np.flatnonzero(np.nan_to_num(np.asarray(det.slow), nan=-np.inf) > limit)
        return int(hit[0]) if hit.size else None
