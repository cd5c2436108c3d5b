"""The run-level stage: each fine stage's run means against the training runs' (batch monitoring).

The paper's runs are groups of 155 samples. A drive that delivers 0.8 of its command moves that
motor's commanded voltage by a fraction of its sample-to-sample spread (the loop compensates it), which
no per-sample limit sees; the run's mean moves by many times the spread of the healthy runs' means. So
each fine stage also has a `quadfdd.monitoring.batch.RunMeanMonitor` fitted on the training runs' means
of its variables over their monitored samples, and each diagnosed run's means are scored against it:
Hotelling's T² with the F limit of a new run, the signed shift of every mean and its Eq. 12
contributions (`quadfdd.fdd.namer` explains a fine stage with them where its per-sample residual
space cannot rank the components).
"""

from __future__ import annotations

import numpy as np

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.monitoring.batch import RunMeanMonitor

RUN_STAGES = ("motor", "rotor")


def fit_run_monitors(feats, variables: dict) -> tuple[dict, dict]:
    """({stage: fitted RunMeanMonitor}, {stage: why it has none}) for the fine stages of `variables`,
    from the training features `feats` (one row per monitored sample, with the run column)."""
    monitors, skipped = {}, {}
    for stage in RUN_STAGES:
        names = variables.get(stage)
        if not names:
            continue
        means = feats.groupby(schema.RUN, sort=False)[names].mean().to_numpy(dtype=float)
        try:
            monitors[stage] = RunMeanMonitor().fit(means, names=names)
        except QuadfddError as exc:
            skipped[stage] = str(exc)
    return monitors, skipped


def score_run(result, monitor: RunMeanMonitor | None, x: np.ndarray) -> None:
    """Attach the run-level T², its limit, the signed shifts and the Eq. 12 contributions of the run's
    means of `x` (the stage's variables over the run's monitored samples) to the stage's `result`."""
    if monitor is None or len(x) == 0:
        return
    mean = np.asarray(x, dtype=float).mean(axis=0, keepdims=True)
    names = [str(c) for c in monitor.feature_names_in_]
    result.run_t2 = float(monitor.t2(mean)[0])
    result.run_t2_limit = float(monitor.t2_limit_)
    result.run_shift = dict(zip(names, map(float, monitor.shift(mean)[0])))
    result.run_contributions = dict(zip(names, map(float, monitor.contributions(mean)[0])))
