"""`PCAMonitor.mean_abs_contributions`: the per-variable mean |contribution| the stages explain with, without
a DataFrame, equal to the frame's own mean bit for bit."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest


@pytest.mark.parametrize("statistic, method", [("t2", "paper"), ("spe", "paper"), ("t2", "complete"),
                                               ("spe", "complete"), ("t2", "rbc"), ("spe", "rbc")])
@pytest.mark.parametrize("n", [1, 9, 700])
def test_mean_abs_contributions_are_the_frames_mean_bit_for_bit(statistic, method, n):
    """The stages' mean |contribution| per variable, computed without a frame, is the DataFrame's
    ``abs().mean()`` exactly (the explanation names motors by these numbers)."""
    from quadfdd.monitoring.pca import PCAMonitor

    rng = np.random.default_rng(n)
    cols = [f"v{i}" for i in range(7)]
    train = pd.DataFrame(rng.normal(size=(400, 7)) @ rng.normal(size=(7, 7)), columns=cols)
    mon = PCAMonitor(n_components=3).fit(train)
    x = rng.normal(size=(n, 7)) * 3.0
    want = {k: float(v) for k, v in mon.contributions(x, statistic=statistic, method=method).abs().mean().items()}
    got = mon.mean_abs_contributions(x, statistic=statistic, method=method)
    assert list(got) == cols and got == want
