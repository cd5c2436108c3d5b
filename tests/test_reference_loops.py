"""The reference path's per-sample rules without a Python loop a sample: the same flags, state and sums, bit for
bit, as stepping each sample in turn (the written-out loops here are the references)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from quadfdd.fdd.motor_evidence import FLIGHT_SLOTS, LEVEL_SLOTS
from quadfdd.flight.scoring.envelope import Settling
from quadfdd.flight.scoring.episodes import FlightRules


def test_settling_steps_are_each_sample_stepped_in_turn():
    rng = np.random.default_rng(2)
    for _ in range(400):
        n = int(rng.integers(0, 300))
        t, reached = np.cumsum(rng.uniform(0.001, 0.05, n)), rng.random(n) < rng.uniform(0.3, 1.0)
        one = Settling(float(rng.uniform(0, 3)))
        chunks = Settling(one.settle_s)
        want = np.array([one.step(float(a), bool(b)) for a, b in zip(t, reached)], dtype=bool)
        cuts = [0, *sorted(rng.integers(0, n + 1, size=3)), n]  # chunks of any size, empty ones too
        got = np.concatenate([chunks.steps(t[a:b], reached[a:b]) for a, b in zip(cuts, cuts[1:])])
        np.testing.assert_array_equal(got, want)
        assert (chunks.start, chunks.near, chunks.done) == (one.start, one.near, one.done)
        np.testing.assert_array_equal(Settling.mask(t, reached, one.settle_s), want)


def _peak_loop(peaks, j, t, ratio, limit):
    """The level since the first passing, one sample at a time (what `FlightRules._peak` computed)."""
    first, total, count = LEVEL_SLOTS
    for k in np.flatnonzero(np.isfinite(ratio)):
        if peaks[j, first] != peaks[j, first]:
            if not ratio[k] > 1.0:
                continue
            peaks[j, first] = t[k]
        peaks[j, total] += ratio[k] * limit
        peaks[j, count] += 1.0


def test_a_motors_level_since_its_first_passing_is_the_sum_one_sample_at_a_time():
    rng = np.random.default_rng(1)
    width = max(*LEVEL_SLOTS, *FLIGHT_SLOTS) + 1
    for _ in range(300):
        limit = np.float64(rng.uniform(0.5, 3.0))
        peaks = np.full((2, width), np.nan)
        peaks[:, [LEVEL_SLOTS[1], LEVEL_SLOTS[2], *FLIGHT_SLOTS]] = 0.0
        peaks[:, 0] = -np.inf
        rules = SimpleNamespace(peaks=peaks.copy(), limit_values=np.array([1.0, limit]))
        want = peaks.copy()
        for _chunk in range(int(rng.integers(1, 5))):
            n = int(rng.integers(0, 400))
            ratio = rng.gamma(2.0, 0.4, size=n) * rng.uniform(0.2, 1.5)
            ratio[rng.random(n) < 0.05] = np.nan
            t = np.cumsum(rng.uniform(0.001, 0.01, n))
            FlightRules._peak(rules, 1, t, ratio)
            _peak_loop(want, 1, t, ratio, limit)
        got = rules.peaks
        slots = list(LEVEL_SLOTS)
        np.testing.assert_array_equal(got[:, slots], want[:, slots])
