"""The alarm rules, written once: the limit ratio, persistence, the trailing mean and the calibrated limits.

Every path that decides an alarm reads this module: the causal flight scorer (`quadfdd log`,
`quadfdd live`), the simulated-run pipeline (`DoubleGranularityFDD.diagnose`) and the calibration of the
false-alarm budget (`quadfdd.fdd.budget.peak_limits`), so that the limit a calibration sets is the limit
of the rule the scorer applies.

- **The limit ratio** (`monitor_ratio`; `quadfdd.monitoring.limits.limit_ratio`, the monitors' own, which
  `PCAMonitor.score_samples` uses too): max(T²/T²_lim, SPE/SPE_lim), 0 for SPE when a monitor keeps
  every component (no residual space).
- **Persistence** (`persistence`): an episode starts when the samples over 1 have lasted `k` samples
  (at least 2; dated at the first of them) and ends when as long a stretch is back at or under 1. In
  time (`span`, seconds from the first to the last sample of a persistent stretch) so that a stream
  with jitter keeps the persistence in seconds; on sample numbers (``t = 0, 1, 2, ...``,
  `sample_span`) it is exactly `k` consecutive samples. The batch forms on sample numbers:
  `first_persistent` (the first episode's first sample) and `persistent_level` (the level
  ``k`` consecutive samples all exceed: a rule at limit ``s`` alarms exactly where the level exceeds
  ``s``, which is what the calibration models).
- **The trailing mean** (`trailing_mean_in_time`, `trailing_mean`): the mean of the last `window`
  seconds (or samples); it speaks once the window holds `need` samples. `mean_episodes` is the rule on
  it: an episode while the mean is over its limit.
- **The calibrated limits** (`RuleLimits`): the α-limits of the monitors times the scales the budget
  calibrated; the one place a scale meets a statistic.

The cores (`persistence`, `trailing_mean_in_time`, `mean_episodes`) are plain loops over float arrays
with their state in a float array: a whole array, any chunks of it or one sample at a time give the
same results, bit for bit, and the loops hold no Python object (a compiler such as numba can take them
as they are). The batch forms on sample numbers are vectorised and tested equal to the cores.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadfdd.monitoring.limits import limit_ratio

#: the flight scorer's slow mean speaks once its window holds this share of the samples it holds at the model's rate
SLOW_FILL = 0.8
#: what a core reports at a sample
NONE, ALARM, CLEAR = 0, 1, 2
#: times within this of a window's edge (s) are on its edge (time stamps are sums of float periods)
EDGE_S = 1e-9


# --------------------------------------------------------------------------------------- the ratio
def monitor_ratio(monitor, t2, spe) -> np.ndarray:
    """`limit_ratio` against a fitted monitor's α-limits."""
    return limit_ratio(t2, spe, monitor.t2_limit_, monitor.spe_limit_)


# ---------------------------------------------------------------------------------- persistence
#: slots of a persistence state: samples over and under in the current stretch, their first times,
#: whether an episode is open, its peak
_OVER, _UNDER, _FIRST_OVER, _FIRST_UNDER, _OPEN, _PEAK = range(6)
#: the slot of a persistence state holding the open episode's peak (read by a caller that skips the outputs)
PEAK_SLOT = _PEAK


def persistence_state() -> np.ndarray:
    """The state of a persistence rule before its first sample."""
    return np.array([0.0, 0.0, np.nan, np.nan, 0.0, 0.0])


def sample_span(k: int, dt: float = 1.0) -> float:
    """Time from the first to the last sample of `k` consecutive samples `dt` apart, less half a period
    (so that jitter of up to half a period neither shortens nor lengthens the rule)."""
    return (max(int(k), 1) - 1) * dt - 0.5 * dt


def persistence(t, value, k: int, span: float, state: np.ndarray):
    """The persistence rule over samples `value` (a ratio to a limit: over means ``> 1``) at times `t`.

    Parameters
    ----------
    t, value : ndarray of shape (n,)
    k : int
        Samples a stretch must hold (with k >= 2: at least 2 samples spanning `span` seconds).
    span : float
        `sample_span` at the rule's period.
    state : ndarray of shape (6,)
        `persistence_state`, updated in place.

    Returns
    -------
    code : ndarray of int8, shape (n,)
        `ALARM` where an episode is confirmed, `CLEAR` where it ends, `NONE` elsewhere.
    start : ndarray of shape (n,)
        At an `ALARM`: the time of the stretch's first sample (NaN elsewhere).
    peak : ndarray of shape (n,)
        While an episode is open, and at its `CLEAR`: its largest value so far (NaN elsewhere).
    """
    n = t.shape[0]
    code = np.zeros(n, dtype=np.int8)
    start = np.full(n, np.nan)
    peak = np.full(n, np.nan)
    k = max(int(k), 1)
    # the state in locals while the loop runs (an array element costs more to read than a local)
    over, under, first_over, first_under = state[_OVER], state[_UNDER], state[_FIRST_OVER], state[_FIRST_UNDER]
    is_open, top = state[_OPEN] != 0.0, state[_PEAK]
    for i in range(n):
        ti, v = t[i], value[i]
        if v > 1.0:
            if over == 0.0:
                first_over = ti
            over += 1.0
            under = 0.0
            if is_open:
                top = max(top, v)
            elif _lasted(over, first_over, ti, k, span):
                is_open, top = True, v
                code[i], start[i] = ALARM, first_over
        else:
            if under == 0.0:
                first_under = ti
            over = 0.0
            under += 1.0
            if is_open and _lasted(under, first_under, ti, k, span):
                is_open = False
                code[i], peak[i] = CLEAR, top
        if is_open:
            peak[i] = top
    state[_OVER], state[_UNDER], state[_FIRST_OVER], state[_FIRST_UNDER] = over, under, first_over, first_under
    state[_OPEN], state[_PEAK] = 1.0 if is_open else 0.0, top
    return code, start, peak


def _lasted(count: float, since: float, t: float, k: int, span: float) -> bool:
    """Whether a stretch of `count` samples since `since` is persistent at `t`."""
    if k <= 1:
        return count >= k
    return count >= 2 and t - since >= span


def first_persistent(over, k: int) -> int | None:
    """First sample of the first episode of `persistence` on sample numbers (`k` consecutive True in
    `over`), or None: the vectorised batch form of the rule's first alarm."""
    over = np.asarray(over, dtype=bool)
    k = max(int(k), 1)
    if k == 1:
        idx = np.flatnonzero(over)
        return int(idx[0]) if idx.size else None
    if over.size < k:
        return None
    c = np.concatenate([[0], np.cumsum(over, dtype=np.int64)])
    idx = np.flatnonzero(c[k:] - c[:-k] == k)
    return int(idx[0]) if idx.size else None


def count_episodes(over, k: int) -> int:
    """How many times `k` consecutive True values start anew in `over`, an episode ending at the first
    False: the episodes of the persistence rule on sample numbers when one sample under clears it."""
    over = np.asarray(over, dtype=bool)
    k = max(int(k), 1)
    if over.size < k:
        return 0
    c = np.concatenate([[0], np.cumsum(over, dtype=np.int64)])
    full = c[k:] - c[:-k] == k
    return int(np.sum(full[1:] & ~full[:-1]) + full[0]) if full.size else 0


def persistent_level(ratio, k: int) -> np.ndarray:
    """At every sample, the largest level the last `k` samples all exceed (their minimum; NaN for the
    first k − 1): the persistence rule at limit ``s`` has a persistent stretch ending there exactly when
    this exceeds ``s``."""
    ratio = np.asarray(ratio, dtype=float)
    k = max(int(k), 1)
    out = np.full(ratio.shape, np.nan)
    if k == 1:
        return ratio.copy()
    if ratio.size >= k:
        # the minimum of k shifted views, one pass each: the same values as a reduction over a
        # sliding window (a minimum is exact), without numpy's slow reduction over a short strided axis
        level = out[k - 1:]
        np.copyto(level, ratio[k - 1:])
        n = ratio.size
        for j in range(1, k):
            np.minimum(level, ratio[k - 1 - j:n - j], out=level)
    return out


def persistent_peak(ratio, k: int) -> float:
    """Largest level `k` consecutive entries of `ratio` all exceed (−inf for fewer than k): a run alarms at
    limit scale ``s`` exactly when its peak exceeds ``s``."""
    level = persistent_level(ratio, k)
    return float(np.max(level[max(int(k), 1) - 1:])) if np.size(ratio) >= max(int(k), 1) else float("-inf")



#: slots of a window-peak state: samples seen, the ring's next slot, the queue's oldest and newest slot and size,
#: the running sum
_SEEN, _SLOT, _QHEAD, _QTAIL, _QSIZE, _SUM = range(6)


def window_peak_state(span: int):
    """(ring, queue values, queue sample numbers, state) of `window_peak` before its first sample."""
    span = max(int(span), 1)
    return np.zeros(span), np.zeros(span), np.zeros(span), np.array([0.0, 0.0, 0.0, span - 1.0, 0.0, 0.0])


def window_peak(value, k: int, window: int, ring, qv, qi, state) -> float:
    """The largest trailing level over a chunk of `value`: with ``window == 0`` the persistent level (the
    minimum of the last `k` samples, `persistent_level`), else the mean of the last `window` samples
    (`trailing_mean`); a level exists once the span is full (as in the batch forms: the first span − 1
    samples of the series have none), −inf when the chunk has none.

    The ring, the minimum's queue (values increasing, with their sample numbers) and `state` come from
    `window_peak_state` and are updated in place: chunks (a simulated flight-minute each, for the
    calibration) give the levels of the whole series. A plain loop: numba compiles it as it is."""
    span = k if window == 0 else window
    seen, slot, head, tail, size, total = (int(state[_SEEN]), int(state[_SLOT]), int(state[_QHEAD]),
                                           int(state[_QTAIL]), int(state[_QSIZE]), state[_SUM])
    best = -math.inf
    for j in range(value.shape[0]):
        v = value[j]
        i = float(seen)
        seen += 1
        if window == 0:
            if size > 0 and qi[head] <= i - k:  # the oldest has left the window
                head = head + 1 if head + 1 < span else 0
                size -= 1
            while size > 0 and qv[tail] >= v:
                tail = tail - 1 if tail > 0 else span - 1
                size -= 1
            tail = tail + 1 if tail + 1 < span else 0
            qv[tail], qi[tail] = v, i
            size += 1
            level = qv[head]
        else:
            if seen > window:
                total -= ring[slot]
            ring[slot] = v
            slot = slot + 1 if slot + 1 < window else 0
            total += v
            level = total / window
        if seen >= span and level > best:
            best = level
    state[_SEEN], state[_SLOT], state[_QHEAD], state[_QTAIL], state[_QSIZE], state[_SUM] = (
        seen, slot, head, tail, size, total)
    return best


def minute_peaks(value, per_minute: int, k: int, window: int | None = None) -> np.ndarray:
    """Each whole `per_minute` chunk's largest `persistent_level` over `k` samples (``window`` None) or
    `trailing_mean` over `window` samples: the batch form of `window_peak` minute by minute (the first
    span − 1 samples of the series have no level; a minute with none peaks at −inf)."""
    value = np.asarray(value, dtype=float)
    n = (value.size // per_minute) * per_minute
    level = persistent_level(value, k) if window is None else trailing_mean(value, window)
    level = np.where(np.isnan(level), -np.inf, level)[:n]
    return level.reshape(-1, per_minute).max(axis=1) if n else np.empty(0)

# ------------------------------------------------------------------------------- trailing mean
#: slots of a trailing-mean state: index of the oldest sample in the ring, samples held, their sum
_HEAD, _COUNT, _TOTAL = range(3)


class TrailingWindow:
    """The samples of a trailing mean in time: a ring of (time, value) and `state` (oldest, count, sum).
    `reserve` grows the ring before a chunk, so that the core never allocates."""

    def __init__(self, capacity: int = 64):
        self.times = np.zeros(max(int(capacity), 1))
        self.values = np.zeros(max(int(capacity), 1))
        self.state = np.zeros(3)

    def reserve(self, more: int) -> None:
        """Room for `more` samples on top of those held."""
        held, cap = int(self.state[_COUNT]), self.times.size
        if held + more <= cap:
            return
        new = max(2 * cap, held + more)
        order = (int(self.state[_HEAD]) + np.arange(held)) % cap
        for name in ("times", "values"):
            old = getattr(self, name)
            grown = np.zeros(new)
            grown[:held] = old[order]
            setattr(self, name, grown)
        self.state[_HEAD] = 0.0


def trailing_mean_in_time(t, value, window_s: float, need: float, times, values, state) -> np.ndarray:
    """The mean of `value` over the samples of the last `window_s` seconds at each sample (those with
    time > t − window_s, to `EDGE_S`), NaN while the window holds fewer than `need`.

    `times`, `values` (a ring of capacity at least the samples held plus n) and `state` are a
    `TrailingWindow`'s, updated in place. The sum is carried from sample to sample (added in, taken
    out), so any chunking gives the same means."""
    out = np.empty(t.shape[0])
    trailing_mean_into(t, value, window_s, need, times, values, state, out)
    return out


def trailing_mean_into(t, value, window_s: float, need: float, times, values, state, out) -> None:
    """`trailing_mean_in_time` written into `out` (n,): no array allocated (a caller scoring one sample)."""
    n = t.shape[0]
    cap = times.shape[0]
    head, count, total = int(state[_HEAD]), int(state[_COUNT]), state[_TOTAL]
    for i in range(n):
        ti, v = t[i], value[i]
        j = head + count
        if j >= cap:
            j -= cap
        times[j], values[j] = ti, v
        count += 1
        total += v
        edge = ti - window_s + EDGE_S
        while count > 0 and times[head] <= edge:
            total -= values[head]
            head += 1
            if head == cap:
                head = 0
            count -= 1
        out[i] = total / count if count >= need else math.nan
    state[_HEAD], state[_COUNT], state[_TOTAL] = head, count, total


def trailing_mean(ratio, w: int) -> np.ndarray:
    """Mean of the last `w` entries of `ratio` at every entry (NaN for the first w − 1): the vectorised
    batch form of `trailing_mean_in_time` on sample numbers with a full window (``need = w``)."""
    ratio = np.asarray(ratio, dtype=float)
    w = max(int(w), 1)
    out = np.full(ratio.shape, np.nan)
    if ratio.size >= w:
        c = np.concatenate([[0.0], np.cumsum(ratio)])
        out[w - 1:] = (c[w:] - c[:-w]) / w
    return out


#: slots of a mean rule's state: whether an episode is open, its peak (mean / limit)
_MEAN_OPEN, _MEAN_PEAK = range(2)
#: the slot of a mean rule's state holding the open episode's peak
MEAN_PEAK_SLOT = _MEAN_PEAK


def mean_state() -> np.ndarray:
    """The state of a mean rule before its first sample."""
    return np.zeros(2)


def mean_episodes(mean, limit: float, state: np.ndarray):
    """The rule on a trailing mean: an episode opens where the mean passes `limit` and ends where it is
    back at or under it (a NaN mean, a window not yet full, decides nothing).

    Returns (code, peak): `ALARM` / `CLEAR` / `NONE` per sample, and the open episode's largest
    mean / limit so far (at its `CLEAR` too; NaN elsewhere). `state` (`mean_state`) is updated in place."""
    n = mean.shape[0]
    code = np.empty(n, dtype=np.int8)
    peak = np.empty(n)
    mean_episodes_into(mean, limit, state, code, peak)
    return code, peak


def mean_episodes_into(mean, limit: float, state: np.ndarray, code, peak) -> None:
    """`mean_episodes` written into `code`, `peak` (n,): no array allocated."""
    n = mean.shape[0]
    is_open, top = state[_MEAN_OPEN] != 0.0, state[_MEAN_PEAK]
    for i in range(n):
        m = mean[i]
        code[i], peak[i] = NONE, math.nan
        if m != m:  # NaN: a window not yet full decides nothing
            if is_open:
                peak[i] = top
            continue
        if m > limit and not is_open:
            is_open, top = True, m / limit
            code[i] = ALARM
            peak[i] = top
        elif is_open:
            if m > limit:
                top = max(top, m / limit)
                peak[i] = top
            else:
                is_open = False
                code[i], peak[i] = CLEAR, top
    state[_MEAN_OPEN], state[_MEAN_PEAK] = 1.0 if is_open else 0.0, top


def flight_rules(t, fast_value, k: int, span: float, fast_state, means_in, limits, windows, needs, times, values,
                 window_states, mean_states, mean, mean_code, mean_peak):
    """The persistence rule and several mean rules over one chunk of the same samples, in one call: the
    cores above composed (`persistence` of `fast_value`; per column r of `means_in` (n, R),
    `trailing_mean_in_time` over `windows[r]` seconds needing `needs[r]` samples, the ring ``times[r]``,
    ``values[r]``, ``window_states[r]``, then `mean_episodes` at ``limits[r]`` with ``mean_states[r]``).
    Writes the means, codes and peaks into `mean`, `mean_code`, `mean_peak` (n, R); returns the
    persistence rule's (code, start, peak)."""
    code, start, peak = persistence(t, fast_value, k, span, fast_state)
    for r in range(means_in.shape[1]):  # (written in place: a chunk of one sample allocates nothing here)
        trailing_mean_into(t, means_in[:, r], windows[r], needs[r], times[r], values[r], window_states[r], mean[:, r])
        mean_episodes_into(mean[:, r], limits[r], mean_states[r], mean_code[:, r], mean_peak[:, r])
    return code, start, peak


# ---------------------------------------------------------------------------- calibrated limits
@dataclass(frozen=True)
class RuleLimits:
    """The limits the rules apply, from a fitted pipeline's calibration: the one place the calibrated
    scales meet the monitors' α-limits.

    Attributes
    ----------
    fast : float
        The fast rule's limit on the detection ratio against the α-limits (the calibrated scale; 1
        without a budget).
    slow : float or None
        The slow rule's limit on the trailing mean of that ratio (None: no slow rule).
    motor : float or None
        The motor rule's limit on the trailing mean of the motor stage's ratio (None: no motor rule).
    calibrated : bool
        Whether a budget set `fast`.
    motors : tuple of (int, float)
        Each motor's limit on the trailing mean of its own loss (`quadfdd.fdd.motor_evidence`); when
        given, the motor rule is theirs.
    """

    fast: float = 1.0
    slow: float | None = None
    motor: float | None = None
    calibrated: bool = False
    motors: tuple = ()

    @classmethod
    def from_calibration(cls, calibration: dict | None) -> RuleLimits:
        cal = calibration or {}
        scale = cal.get("scale")
        return cls(fast=float(scale) if scale is not None else 1.0,
                   slow=None if cal.get("slow_limit") is None else float(cal["slow_limit"]),
                   motor=None if cal.get("motor_scale") is None else float(cal["motor_scale"]),
                   calibrated=scale is not None,
                   motors=tuple(sorted((int(c), float(r["limit"])) for c, r in (cal.get("motors") or {}).items())))

    def detection_limits(self, monitor) -> tuple[float, float]:
        """The detection monitor's (T², SPE) limits the fast rule applies: its α-limits times `fast`."""
        return float(monitor.t2_limit_) * self.fast, float(monitor.spe_limit_) * self.fast

    def alpha_ratio(self, stage):
        """The detection ratio against the α-limits of a `StageResult` scored at the fast rule's limits
        (`detection_limits`)."""
        return limit_ratio(stage.t2, stage.spe, stage.t2_limit, stage.spe_limit) * self.fast

    def fast_ratio(self, ratio):
        """The detection ratio against the α-limits, as a ratio to the fast rule's limit."""
        return ratio / self.fast

    def slow_input(self, ratio):
        """What the slow mean averages: each ratio at most at the fast limit (what is over it is the fast
        rule's to judge, and one spike does not carry a mean for a whole window)."""
        return np.minimum(ratio, self.fast)


def window_samples(window_s: float | None, dt: float) -> int | None:
    """A window of `window_s` seconds in samples of period `dt` (at least 1; None without a window)."""
    if window_s is None or not (dt > 0) or not math.isfinite(dt):
        return None
    return max(1, int(round(window_s / dt)))
