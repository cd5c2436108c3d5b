"""A false-alarm budget the user states, met by calibrating the detection limit on healthy data.

The run verdict "fault" means: the detection stage's T² or SPE stays over its limit for `persistence`
consecutive samples somewhere in the run. Limits at the 99 % quantile of the training samples say
nothing about how often a whole healthy run does that (exceedances cluster, runs are long), so the
limit is scaled until the rate of such alarms on *held-out* healthy data matches the budget:

1. **Held-out peaks.** Split the healthy training data into groups (the runs of the rig; blocks of
   `block_s` seconds of a flight), leave each out in turn, fit the detection stage on the rest and
   score the group left out. Its *persistent peak* is the largest r for which `persistence`
   consecutive samples all have max(T²/T²_lim, SPE/SPE_lim) > r: the group alarms at a limit scale s
   exactly when its peak exceeds s.
2. **Tail.** The budget is far in the tail (1 % of runs, or 0.01 alarms per flight-minute) and there
   are 15 runs, so the peaks' distribution is modelled rather than counted: the logarithms of maxima
   follow a Gumbel law (extreme-value type I), fitted by maximum likelihood; s is its (1 − p)
   quantile, p the budget per group (per run, or per minute × the block's minutes).
3. **Enough data.** Fewer than `MIN_GROUPS` groups cannot fit a tail: the verdict is then
   ``inconclusive`` with the reason (how much healthy data there is and how much is needed).

`evaluate` checks the result on held-out runs of many seeds (binomial 95 % interval of the achieved
rate against the budget).
"""

from __future__ import annotations

import numpy as np

#: fewest held-out groups a Gumbel tail is fitted to
MIN_GROUPS = 6
UNITS = ("run", "minute")


def persistent_peak(ratio, k: int) -> float:
    """Largest r such that `k` consecutive entries of `ratio` all exceed r (−inf for fewer than k)."""
    ratio = np.asarray(ratio, dtype=float)
    k = max(int(k), 1)
    if ratio.size < k:
        return float("-inf")
    if k == 1:
        return float(ratio.max())
    from numpy.lib.stride_tricks import sliding_window_view

    return float(sliding_window_view(ratio, k).min(axis=1).max())


def trailing_mean(ratio, w: int) -> np.ndarray:
    """Mean of the last `w` entries of `ratio` at every entry (NaN for the first w − 1): causal, so the
    same number a live monitor could compute."""
    ratio = np.asarray(ratio, dtype=float)
    w = max(int(w), 1)
    out = np.full(ratio.shape, np.nan)
    if ratio.size >= w:
        c = np.concatenate([[0.0], np.cumsum(ratio)])
        out[w - 1:] = (c[w:] - c[:-w]) / w
    return out


def gumbel_quantile(peaks, exceedance: float) -> float:
    """The value a Gumbel law fitted to log(`peaks`) exceeds with probability `exceedance`."""
    from scipy import stats

    logp = np.log(np.maximum(np.asarray(peaks, dtype=float), 1e-12))
    loc, scale = stats.gumbel_r.fit(logp)
    return float(np.exp(stats.gumbel_r.ppf(1.0 - exceedance, loc=loc, scale=scale)))


def binomial_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Clopper–Pearson interval of a proportion k/n."""
    from scipy import stats

    if n <= 0:
        return (float("nan"), float("nan"))
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="exact")
    return (float(ci.low), float(ci.high))


def calibrate(peaks, budget: float, unit: str = "run", group_minutes=None) -> dict:
    """Limit scale meeting `budget` from the held-out persistent peaks of healthy groups.

    Parameters
    ----------
    peaks : sequence of float
        One persistent peak per held-out group (`persistent_peak`).
    budget : float
        False alarms per run (``unit="run"``) or per flight-minute (``unit="minute"``).
    group_minutes : float, optional
        Length of one group (minutes), for ``unit="minute"``.

    Returns
    -------
    dict
        ``status`` ("calibrated" or "inconclusive"), ``scale`` (None when inconclusive), ``reason``,
        ``n_groups``, ``exceedance`` (per group), ``peaks``.
    """
    peaks = [float(p) for p in peaks if np.isfinite(p)]
    out = {"budget": float(budget), "unit": unit, "n_groups": len(peaks), "peaks": peaks}
    per_group = budget if unit == "run" else budget * float(group_minutes)
    out["exceedance"] = per_group
    if len(peaks) < MIN_GROUPS:
        out.update(status="inconclusive", scale=None,
                   reason=f"{len(peaks)} held-out group(s) of healthy data; the false-alarm budget needs at "
                          f"least {MIN_GROUPS}")
        return out
    if not 0 < per_group < 0.5:
        out.update(status="inconclusive", scale=None,
                   reason=f"a budget of {budget:g} per {unit} is {per_group:.3g} per group: choose a budget "
                          "below 0.5 per group")
        return out
    out.update(status="calibrated", scale=gumbel_quantile(peaks, per_group), reason="")
    return out
