"""The slow detection (`DoubleGranularityFDD.slow_s`): a trailing mean of the detection statistic with
its own calibrated limit, for small persistent shifts the fast rule lets pass."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from quadfdd.core.errors import QuadfddError
from quadfdd.fdd.alarm import AlarmRule
from quadfdd.fdd.result import StageResult
from quadfdd.fdd.rules import trailing_mean
from quadfdd.runs.pipeline import DoubleGranularityFDD


def test_trailing_mean_is_the_mean_of_the_last_w_values():
    x = np.random.default_rng(0).gamma(2.0, size=57)
    for w in (1, 4, 57):
        got = trailing_mean(x, w)
        assert np.isnan(got[: w - 1]).all()
        want = [x[k - w + 1:k + 1].mean() for k in range(w - 1, len(x))]
        np.testing.assert_allclose(got[w - 1:], want, rtol=1e-12)
    assert np.isnan(trailing_mean(x, 58)).all()


def test_a_shift_under_the_fast_limit_alarms_when_its_mean_passes_the_slow_limit():
    """Every sample at 0.5 x the calibrated (x10) fast limit: 5 x the α-limit, over a slow limit of 2 once
    a full window (10 samples at 0.1 s) is in; the fast rule never fires."""
    n = 40
    t = np.arange(n) * 0.1
    det = StageResult(variables=["a"], t2=[5.0] * n, spe=[0.0] * n, t2_limit=10.0, spe_limit=1.0, alarmed=False,
                      first_alarm=None, strength=0.5)
    run = pd.DataFrame({"t": t})
    at = AlarmRule(slow_s=1.0).slow_detection(det, run, {"scale": 10.0, "slow_limit": 2.0})
    assert at == 9
    assert det.over_limit().tolist() == [False] * 9 + [True] * (n - 9)
    # the same shift under the slow limit: nothing
    det2 = StageResult(variables=["a"], t2=[1.0] * n, spe=[0.0] * n, t2_limit=10.0, spe_limit=1.0, alarmed=False,
                       first_alarm=None, strength=0.1)
    assert AlarmRule(slow_s=1.0).slow_detection(det2, run, {"scale": 10.0, "slow_limit": 2.0}) is None
    assert not det2.over_limit().any()
    # without a calibrated slow limit (budget off or inconclusive), or without a window: no slow detection
    assert AlarmRule(slow_s=1.0).slow_detection(det, run, {"scale": None}) is None
    assert AlarmRule(slow_s=None).slow_detection(det, run, {"scale": 10.0, "slow_limit": 2.0}) is None


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), "5"])
def test_slow_s_must_be_a_positive_number_of_seconds(bad):
    with pytest.raises(QuadfddError, match="slow_s must be None or a finite number > 0"):
        DoubleGranularityFDD(alarm=AlarmRule(slow_s=bad))._validate_params()
