"""The alarm rules (`quadfdd.fdd.rules`) against brute-force computations, and their cores fed
whole, in chunks or sample by sample (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadfdd.fdd import rules
from quadfdd.fdd.rules import ALARM, CLEAR

ratios = st.lists(st.floats(0.0, 3.0, allow_nan=False), min_size=0, max_size=120)
ks = st.integers(1, 6)


def _chunks(n: int, sizes) -> list[slice]:
    out, i, j = [], 0, 0
    while i < n:
        step = max(1, sizes[j % len(sizes)]) if sizes else n
        out.append(slice(i, min(n, i + step)))
        i, j = i + step, j + 1
    return out


def _brute_episodes(value, k):
    """(start, confirmed, stop, peak) of each episode on sample numbers, by a plain reading of the rule:
    k consecutive samples over 1 confirm an episode dated at the first; k consecutive at or under 1 end it."""
    eps, over, under, first, open_ = [], 0, 0, None, None
    for i, v in enumerate(value):
        if v > 1:
            first = i if over == 0 else first
            over, under = over + 1, 0
            if open_ is not None:
                open_[3] = max(open_[3], v)
            elif over >= k:
                open_ = [first, i, None, v]
                eps.append(open_)
        else:
            over, under = 0, under + 1
            if open_ is not None and under >= k:
                open_[2], open_ = i, None
    return [tuple(e) for e in eps]


def _core_episodes(t, value, k, span, parts):
    state = rules.persistence_state()
    eps, open_ = [], None
    for part in parts:
        code, start, peak = rules.persistence(t[part], value[part], k, span, state)
        for j in range(len(code)):
            i = part.start + j
            if code[j] == ALARM:
                open_ = [float(start[j]), float(t[i]), None, float(peak[j])]
                eps.append(open_)
            elif code[j] == CLEAR:
                open_[2], open_[3], open_ = float(t[i]), float(peak[j]), None
            elif open_ is not None:
                open_[3] = float(peak[j])
    return [tuple(e) for e in eps]


@settings(max_examples=150, deadline=None)
@given(ratios, ks, st.lists(st.integers(1, 9), min_size=1, max_size=4))
def test_persistence_on_sample_numbers_is_k_consecutive_samples_in_any_chunks(value, k, sizes):
    value = np.asarray(value, dtype=float)
    t = np.arange(len(value), dtype=float)
    want = [tuple(float(x) if x is not None else None for x in e) for e in _brute_episodes(value, k)]
    span = rules.sample_span(k)
    assert _core_episodes(t, value, k, span, [slice(0, len(value))]) == want
    assert _core_episodes(t, value, k, span, _chunks(len(value), sizes)) == want
    assert _core_episodes(t, value, k, span, _chunks(len(value), [1])) == want
    # the batch form: the first episode's first sample
    first = rules.first_persistent(value > 1, k)
    assert first == (None if not want else int(want[0][0]))


@settings(max_examples=100, deadline=None)
@given(ratios, ks)
def test_the_persistent_level_says_where_the_rule_at_that_limit_alarms(value, k):
    """A persistent stretch at limit s ends at a sample exactly where the persistent level exceeds s, and
    the persistent peak is the largest level: a run alarms at scale s exactly when its peak exceeds s."""
    value = np.asarray(value, dtype=float)
    level = rules.persistent_level(value, k)
    for i in range(len(value)):
        want = min(value[i - k + 1:i + 1]) if i >= k - 1 else np.nan
        assert (np.isnan(level[i]) and np.isnan(want)) or level[i] == want
    peak = rules.persistent_peak(value, k)
    for s in (0.5, 1.0, 1.7, 2.5):
        alarms = rules.first_persistent(value > s, k) is not None
        assert alarms == (peak > s)


@settings(max_examples=120, deadline=None)
@given(st.lists(st.floats(0.0, 3.0, allow_nan=False), min_size=0, max_size=150), st.integers(1, 30),
       st.lists(st.integers(1, 17), min_size=1, max_size=4), st.floats(0.0, 0.45))
def test_the_trailing_mean_in_time_is_the_brute_force_mean_in_any_chunks(value, w, sizes, jitter):
    """Times with jitter (up to 0.45 of a period): the mean of the samples with time > t - w, once `need`
    of them are in; whole, in chunks and sample by sample bit for bit the same."""
    value = np.asarray(value, dtype=float)
    n = len(value)
    rng = np.random.default_rng(n + w)
    t = np.arange(n) + rng.uniform(-jitter, jitter, size=n)
    t = np.maximum.accumulate(t + np.arange(n) * 1e-6)
    need = rules.SLOW_FILL * w

    def fed(parts):
        win = rules.TrailingWindow(2)
        out = []
        for p in parts:
            win.reserve(p.stop - p.start)
            out.append(rules.trailing_mean_in_time(t[p], value[p], float(w), need, win.times, win.values, win.state))
        return np.concatenate(out) if out else np.zeros(0)

    whole = fed([slice(0, n)])
    for parts in (_chunks(n, sizes), _chunks(n, [1])):
        np.testing.assert_array_equal(fed(parts), whole)
    for i in range(n):
        inside = (t[:i + 1] > t[i] - w + rules.EDGE_S)
        want = value[:i + 1][inside].mean() if inside.sum() >= need else np.nan
        np.testing.assert_allclose(whole[i], want, rtol=1e-9, atol=1e-12, equal_nan=True)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(0.0, 3.0, allow_nan=False), min_size=0, max_size=150), st.integers(1, 30))
def test_the_batch_trailing_mean_is_the_core_on_sample_numbers_with_a_full_window(value, w):
    value = np.asarray(value, dtype=float)
    t = np.arange(len(value), dtype=float)
    win = rules.TrailingWindow(len(value) + 1)
    core = rules.trailing_mean_in_time(t, value, float(w), float(w), win.times, win.values, win.state)
    np.testing.assert_allclose(rules.trailing_mean(value, w), core, rtol=1e-9, atol=1e-12, equal_nan=True)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.one_of(st.floats(0.0, 3.0), st.just(float("nan"))), min_size=0, max_size=80),
       st.lists(st.integers(1, 9), min_size=1, max_size=3))
def test_mean_episodes_open_over_the_limit_and_close_at_or_under_it(mean, sizes):
    mean = np.asarray(mean, dtype=float)
    limit = 1.3
    want, open_ = [], None  # (alarm index, clear index, peak)
    for i, m in enumerate(mean):
        if np.isnan(m):
            continue
        if m > limit and open_ is None:
            open_ = [i, None, m / limit]
            want.append(open_)
        elif open_ is not None:
            if m > limit:
                open_[2] = max(open_[2], m / limit)
            else:
                open_[1], open_ = i, None
    for parts in ([slice(0, len(mean))], _chunks(len(mean), sizes)):
        state = rules.mean_state()
        got, cur = [], None
        for p in parts:
            code, peak = rules.mean_episodes(mean[p], limit, state)
            for j, c in enumerate(code):
                if c == ALARM:
                    cur = [p.start + j, None, peak[j]]
                    got.append(cur)
                elif c == CLEAR:
                    cur[1], cur[2], cur = p.start + j, peak[j], None
                elif cur is not None:
                    cur[2] = peak[j]
        assert [(a, b) for a, b, _ in got] == [(a, b) for a, b, _ in want]
        np.testing.assert_allclose([c for _, _, c in got], [c for _, _, c in want], rtol=1e-12)


def test_the_limit_ratio_and_the_calibrated_limits():
    t2, spe = np.array([1.0, 4.0, 2.0]), np.array([3.0, 1.0, 0.5])
    np.testing.assert_array_equal(rules.limit_ratio(t2, spe, 2.0, 1.5), [2.0, 2.0, 1.0])
    np.testing.assert_array_equal(rules.limit_ratio(t2, spe, 2.0, 0.0), t2 / 2.0)  # no residual space
    lim = rules.RuleLimits.from_calibration({"scale": 4.0, "slow_limit": 1.5, "motor_scale": 2.0})
    assert (lim.fast, lim.slow, lim.motor, lim.calibrated) == (4.0, 1.5, 2.0, True)

    class Mon:
        t2_limit_, spe_limit_ = 2.0, 0.5

    assert lim.detection_limits(Mon) == (8.0, 2.0)
    np.testing.assert_array_equal(lim.slow_input(np.array([1.0, 5.0])), [1.0, 4.0])
    assert rules.RuleLimits.from_calibration({"status": "off", "scale": None}) == rules.RuleLimits()


@pytest.mark.parametrize("k, dt", [(1, 0.05), (2, 0.05), (5, 0.01)])
def test_persistence_in_time_keeps_its_seconds_under_jitter(k, dt):
    """At the model's period with up to 40 % jitter, an alarm needs exactly k samples over the limit."""
    rng = np.random.default_rng(k)
    for _ in range(50):
        n = 40
        t = np.arange(n) * dt + rng.uniform(-0.2, 0.2, size=n) * dt
        value = np.where(rng.random(n) < 0.5, 2.0, 0.5)
        code, start, _ = rules.persistence(t, value, k, rules.sample_span(k, dt), rules.persistence_state())
        ref, _, _ = rules.persistence(np.arange(n, dtype=float), value, k, rules.sample_span(k),
                                      rules.persistence_state())
        np.testing.assert_array_equal(code, ref)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(0.01, 3.0, allow_nan=False), min_size=0, max_size=120), st.integers(1, 12),
       st.booleans(), st.integers(1, 25))
def test_the_window_peak_in_minutes_is_the_batch_levels_minute_by_minute(value, span, mean, per_minute):
    """`window_peak` over chunks of one minute each (the calibration's simulated minutes) against the
    batch forms (`persistent_level`, `trailing_mean`) and a brute-force loop; compiled, the same bits."""
    value = np.asarray(value, dtype=float)
    k, window = (1, span) if mean else (span, None)
    batch = rules.minute_peaks(value, per_minute, k, window)
    ring, qv, qi, state = rules.window_peak_state(span)
    core = [rules.window_peak(value[m * per_minute:(m + 1) * per_minute], k, window or 0, ring, qv, qi, state)
            for m in range(len(value) // per_minute)]
    brute = []
    for m in range(len(value) // per_minute):
        levels = [value[i - span + 1:i + 1].mean() if mean else value[i - span + 1:i + 1].min()
                  for i in range(m * per_minute, (m + 1) * per_minute) if i >= span - 1]
        brute.append(max(levels, default=-np.inf))
    np.testing.assert_allclose(core, brute, rtol=1e-9)
    np.testing.assert_allclose(batch, brute, rtol=1e-9)
    if not mean:
        np.testing.assert_array_equal(core, brute)  # a minimum is exact
    try:
        from quadfdd.fdd import rules_compiled
    except ImportError:
        return
    ring, qv, qi, state = rules_compiled.window_peak_state(span)
    fast = [rules_compiled.window_peak(value[m * per_minute:(m + 1) * per_minute], k, window or 0, ring, qv, qi,
                                       state) for m in range(len(value) // per_minute)]
    np.testing.assert_array_equal(fast, core)
