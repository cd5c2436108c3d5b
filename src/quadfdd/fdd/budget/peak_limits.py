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
4. **Never below the plain limits.** A scale below 1 would put the limit under the α-quantile of the
   training samples themselves: more healthy data could then make the verdict worse. Every scale is
   at least 1.

Flight-minutes (`ar_calibrate`). A budget of 0.01 alarms per flight-minute on 5 s blocks is one alarm
in 1,200 blocks; a Gumbel law fitted to the maxima of a dozen blocks extrapolates that far on almost
no data. For flights the held-out statistic itself is modelled instead (statistical process
control's route for autocorrelated statistics): the logarithm of each held-out block's
max(T²/limit, SPE/limit) series is fitted by one pooled autoregressive model AR(p) (p by BIC, up
to `AR_MAX_ORDER`; residuals resampled from the fit's own), long healthy flights are simulated from
it, and the limit is read where the simulated flight-minutes alarm at the budget (the persistent
alarm of the fast rule, the trailing mean of the slow rule). Its uncertainty comes from a bootstrap
over the held-out blocks (each replicate refits the AR model on resampled blocks); the verdict uses
the replicates' `CONSERVATIVE_QUANTILE` (a higher limit: fewer false alarms), never below the largest
level a held-out block itself reached, and the result says how many held-out minutes the tail rests on
and how many flight-minutes counting it would need. The quantile is read from a normal law fitted to the
replicates' logarithms (a replicate's limit is the exponential of a Gumbel quantile of log peaks: its
logarithm is close to normal), not counted among them: with `N_BOOT` replicates the counted 90 %
quantile moved the limit ~2x from one random draw to the next, the fitted one moves it less for the
same cost (`benchmarks/flight_calibration.py --stability` measures it over seeds).

`evaluate` checks the result on held-out runs of many seeds (binomial 95 % interval of the achieved
rate against the budget).
"""

from __future__ import annotations

import numpy as np

from quadfdd.fdd.budget.ar_simulation import LaggedSeries, fit_lagged, gumbel_fit, gumbel_ppf, simulate_peaks
from quadfdd.fdd.budget.between_flights import new_flight
from quadfdd.fdd.rules import persistent_peak, trailing_mean
from quadfdd.monitoring.limits import normal_quantile

#: fewest held-out groups a Gumbel tail is fitted to
MIN_GROUPS = 6
UNITS = ("run", "minute")


def gumbel_quantile(peaks, exceedance: float) -> float:
    """The value a Gumbel law fitted to log(`peaks`) exceeds with probability `exceedance`."""
    logp = np.log(np.maximum(np.asarray(peaks, dtype=float), 1e-12))
    loc, scale = gumbel_fit(logp)
    return float(np.exp(gumbel_ppf(1.0 - exceedance, loc, scale)))


def binomial_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Clopper–Pearson interval of a proportion k/n."""
    from scipy import stats

    if n <= 0:
        return (float("nan"), float("nan"))
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="exact")
    return (float(ci.low), float(ci.high))


def _too_few(out: dict, n: int) -> dict:
    """`out` marked inconclusive: `n` held-out groups cannot fit a tail."""
    out.update(status="inconclusive", scale=None,
               reason=f"{n} held-out group(s) of healthy data; the false-alarm budget needs at least {MIN_GROUPS}")
    return out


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
        return _too_few(out, len(peaks))
    if not 0 < per_group < 0.5:
        out.update(status="inconclusive", scale=None,
                   reason=f"a budget of {budget:g} per {unit} is {per_group:.3g} per group: choose a budget "
                          "below 0.5 per group")
        return out
    # never below the plain α-limits: more healthy data must not lower a limit under its own quantile
    fitted = gumbel_quantile(peaks, per_group)
    out.update(status="calibrated", scale=max(fitted, 1.0), scale_point=fitted, floored=bool(fitted < 1.0), reason="")
    return out


#: highest order of the autoregressive model of the log statistic
AR_MAX_ORDER = 5
#: simulated flight-minutes behind the point estimate, and behind each bootstrap replicate
SIM_MINUTES, BOOT_MINUTES = 400, 50
#: bootstrap replicates over the held-out groups (more, shorter replicates: the spread between replicates
#: is the held-out blocks' sampling uncertainty, which more replicates measure more finely)
N_BOOT = 80
#: the limit the verdict uses: this quantile of the bootstrap replicates (a conservative bound)
CONSERVATIVE_QUANTILE = 0.9
#: at most this many samples are simulated for the point estimate, and for each replicate (the minutes
#: shrink at high rates; at least 20 minutes are simulated)
MAX_SIM_SAMPLES, MAX_BOOT_SAMPLES = 1_000_000, 250_000


def fit_ar(series, max_order: int = AR_MAX_ORDER) -> dict:
    """One pooled AR(p) model of several series (each its own stretch, no lag across two).

    Returns ``mean``, ``phi`` (p,), ``residuals`` (pooled), ``order``. The order minimises BIC; a
    fit that is not stationary falls back to the largest stationary lower order (AR(1) clipped)."""
    lagged, used, max_order = _lagged(series, max_order)
    return fit_lagged(lagged, range(len(used)), max_order)


def _lagged(series, max_order: int) -> tuple[LaggedSeries, list, int]:
    """The series an AR fit of up to `max_order` uses (those long enough; AR(1) on those of 3 samples
    or more when none is), lagged once for every fit of them and of their bootstrap replicates; their
    indices in `series`; the order."""
    used = [i for i, y in enumerate(series) if len(y) > max_order + 2]
    if not used:
        used = [i for i, y in enumerate(series) if len(y) >= 3]
        max_order = 1
    return LaggedSeries([series[i] for i in used], max_order), used, max_order


def _level_at(ar: dict, minutes: float, dt: float, k: int, window, budget: float, rng,
              max_samples: int = MAX_SIM_SAMPLES, clip=None, offset=None) -> float:
    """The level the simulated flight-minutes pass at `budget` per minute (Gumbel tail of the
    simulated minutes' maxima: hundreds of them, not the dozen held-out blocks); `offset` (m, τ): each
    simulated minute is of a new flight, its level shifted by a draw of N(m, τ²) (`between`)."""
    per_minute = max(int(round(60.0 / dt)), 1)
    n_min = int(max(20, min(minutes, max_samples // per_minute)))
    shift = None if offset is None else rng.normal(offset[0], offset[1], n_min)
    peaks = simulate_peaks(ar, n_min, per_minute, k, window, rng, clip, shift)
    return gumbel_quantile(peaks, min(budget, 0.5))


def ar_calibrate(series, budget: float, dt: float, persistence: int, window: int | None = None,
                 block_minutes: float | None = None, seed: int = 0, clip: float | None = None,
                 between=None) -> dict:
    """Limit scale meeting `budget` alarms per flight-minute, from held-out healthy statistic series.

    Parameters
    ----------
    series : list of ndarray
        One held-out group's max(T²/limit, SPE/limit) against the α-limits, per group.
    budget : float
        Alarms per flight-minute this rule may make.
    dt : float
        Sampling period (s).
    persistence : int
        The fast rule's consecutive samples (ignored with `window`).
    window : int, optional
        The slow rule: the trailing mean over this many samples.
    clip : float, optional
        With `window`: each sample's ratio enters the mean at most at this level (the fast rule's limit:
        what is over it is the fast rule's to judge, and one spike does not carry a mean for a window).
    block_minutes : float, optional
        Length of a group, for the extrapolation statement.
    between : (ndarray, float), optional
        The usual training flights' offsets b_f and the floor τ₀ (`quadfdd.fdd.budget.between_flights`): every
        simulated minute is of a new flight, shifted by N(m, τ²); each bootstrap replicate resamples
        the flights too. None: the series' own variation only.

    Returns
    -------
    dict
        ``status``, ``scale`` (the conservative bound, at least 1), ``scale_point`` (the point
        estimate), ``scale_interval`` (the replicates' 5 % and 95 %), ``n_groups``, ``held_out_minutes``,
        ``minutes_to_count`` (flight-minutes that would show 3 alarms at the budget: counting the rate
        rather than modelling it), ``ar_order``, ``method``.
    """
    series = [np.log(np.maximum(np.asarray(r, dtype=float), 1e-9)) for r in series if len(r)]
    series = [y[np.isfinite(y)] for y in series]
    held = float(sum(len(y) for y in series) * dt / 60.0)
    out = {"budget": float(budget), "unit": "minute", "method": "ar-simulation", "n_groups": len(series),
           "held_out_minutes": held, "minutes_to_count": 3.0 / budget if budget > 0 else None,
           "block_minutes": block_minutes}
    if len(series) < MIN_GROUPS:
        return _too_few(out, len(series))
    if not 0 < budget < 0.5:
        out.update(status="inconclusive", scale=None,
                   reason=f"a budget of {budget:g} per minute cannot be met: choose one below 0.5")
        return out
    rng = np.random.default_rng(seed)
    k = max(int(persistence), 1)
    # every block lagged once: each replicate's fit is a row selection of the same stack
    lagged, used, order = _lagged(series, AR_MAX_ORDER)
    where = {i: j for j, i in enumerate(used)}
    ar = fit_lagged(lagged, range(len(used)), order)
    offsets = None if between is None else np.asarray(between[0], dtype=float)
    point = _level_at(ar, SIM_MINUTES, dt, k, window, budget, rng, clip=clip,
                      offset=None if between is None else new_flight(offsets, between[1]))
    reps = []
    for _ in range(N_BOOT):
        pick = rng.integers(0, len(series), size=len(series))
        off = None
        if between is not None:  # the flights resampled too: the sampling uncertainty of m and τ
            off = new_flight(offsets[rng.integers(0, len(offsets), size=len(offsets))], between[1])
        reps.append(_level_at(_fit_pick(series, pick, lagged, where, order), BOOT_MINUTES, dt, k, window,
                              budget, rng, MAX_BOOT_SAMPLES, clip, off))
    reps = np.asarray(reps)
    bound = replicate_quantile(reps, CONSERVATIVE_QUANTILE)
    # the data's own floor: no held-out block of healthy flight alarms at the limit (the model's tail may
    # extrapolate, but it must not contradict what was observed), and never below the α-limits
    seen = max(float(np.max(_observed_levels(np.exp(y) if clip is None else np.minimum(np.exp(y), clip), k, window)))
               for y in series)
    out.update(status="calibrated", reason="", ar_order=ar["order"], scale_point=max(float(point), 1.0),
               scale=max(bound, float(point), seen, 1.0), observed_max=seen,
               scale_interval=[max(float(np.quantile(reps, 0.05)), 1.0), max(float(np.quantile(reps, 0.95)), 1.0)],
               floored=bool(max(bound, point) < max(seen, 1.0)))
    return out


def replicate_quantile(reps, q: float) -> float:
    """The `q` quantile of the bootstrap replicates' limits from a normal law fitted to their logarithms
    (module docstring): exp(mean + z_q sd) of log(`reps`)."""
    logs = np.log(np.maximum(np.asarray(reps, dtype=float), 1e-12))
    sd = float(np.std(logs, ddof=1)) if logs.size >= 2 else 0.0
    return float(np.exp(np.mean(logs) + float(normal_quantile(q)) * sd))


def _fit_pick(series, pick, lagged: LaggedSeries, where: dict, order: int) -> dict:
    """`fit_ar` of the bootstrap replicate `pick` (indices into `series`), from the lagged stack: the
    replicate's series that the whole set's fit uses are the ones its own fit uses."""
    chosen = [where[i] for i in pick if i in where]
    return fit_lagged(lagged, chosen, order) if chosen else fit_ar([series[i] for i in pick])


def _observed_levels(ratio: np.ndarray, k: int, window: int | None) -> np.ndarray:
    """A held-out series' persistent levels (fast rule) or trailing means (slow rules; the whole series'
    mean when it is shorter than the window)."""
    if window is None:
        return np.array([persistent_peak(ratio, k)])
    w = min(window, len(ratio))
    return trailing_mean(ratio, w)[w - 1:]
