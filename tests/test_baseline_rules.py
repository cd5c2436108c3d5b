"""The rules a user already has (`quadfdd.flight.baseline_rules`) on synthetic series whose answer is
known by construction."""

from __future__ import annotations

import numpy as np
import pytest

from quadfdd.core.errors import NotFittedError, QuadfddError
from quadfdd.flight import baseline_rules as fb


def test_trim_ratios_and_middle_rows_by_hand():
    assert fb.trim_ratios([[1.0, 1.0, 1.0, 2.0], [1.0, 1.0, 1.0, 2.0]]) == pytest.approx([0.8, 0.8, 0.8, 1.6])
    t = np.arange(0.0, 10.01, 0.5)
    keep = fb.middle_rows(t, 0.5)
    assert t[keep].min() == 2.5 and t[keep].max() == 7.5
    with pytest.raises(QuadfddError, match="shape"):
        fb.trim_ratios([1.0, 2.0])


def _flight(rng, seconds=60.0, rate=10.0, boost=None):
    t = np.arange(0.0, seconds, 1.0 / rate)
    c = 0.4 + 0.01 * rng.standard_normal((t.size, 4))
    if boost is not None:
        motor, factor = boost
        c[:, motor - 1] *= factor
    return t, c


def test_trim_rule_names_the_motor_that_needs_more_command_and_passes_a_healthy_flight():
    rng = np.random.default_rng(0)
    rule = fb.TrimRule().fit([_flight(rng) for _ in range(3)])
    assert rule.k_ >= fb.TRIM_MIN_K and rule.n_flights_ == 3 and rule.n_blocks_ == 3 * 5  # 5 whole 5 s blocks in the middle 30 s of each
    healthy = rule.diagnose(*_flight(rng))
    assert not healthy.flagged, healthy.z
    weak = rule.diagnose(*_flight(rng, boost=(2, 1.15)))
    assert weak.motors[0] == 2 and weak.z[1] > rule.k_
    # the other three share the motor-2 excess in the all-motor mean: all pushed down by the same amount
    assert np.ptp(weak.ratios[[0, 2, 3]]) < 0.01


def test_trim_rule_k_is_the_smallest_that_passes_each_held_out_healthy_flight():
    rng = np.random.default_rng(1)
    flights = [_flight(rng) for _ in range(3)] + [_flight(rng, boost=(4, 1.03))]  # one healthy flight trims off
    rule = fb.TrimRule(min_k=0.0).fit(flights)
    worst = []
    for j in range(len(flights)):  # independent computation of the leave-one-flight-out z-scores
        blocks = []
        for i, (t, c) in enumerate(flights):
            if i == j:
                continue
            m = fb.middle_rows(t)
            for a in np.arange(t[m][0], t[m][-1], fb.TRIM_BLOCK_S)[:-1]:
                sel = (t[m] >= a) & (t[m] < a + fb.TRIM_BLOCK_S)
                blocks.append(c[m][sel].mean(axis=0) / c[m][sel].mean())
        blocks = np.array(blocks)
        t, c = flights[j]
        r = c[fb.middle_rows(t)].mean(axis=0) / c[fb.middle_rows(t)].mean()
        worst.append(np.max(np.abs(r - blocks.mean(axis=0)) / blocks.std(axis=0, ddof=1)))
    assert rule.k_ == pytest.approx(max(worst))
    assert not any(rule.diagnose(*f).flagged for f in flights[:3])
    assert fb.TrimRule(k=2.5).fit(flights).k_ == 2.5
    with pytest.raises(NotFittedError):
        fb.TrimRule().diagnose(*flights[0])


def test_first_held_counts_samples_as_a_firmware_counter_does():
    t = np.arange(0.0, 3.0, 0.1)
    cond = np.zeros(t.size, dtype=bool)
    cond[3:13] = True  # 10 samples = 1.0 s
    assert fb.first_held(t, cond, 1.0) == 12
    cond[8] = False  # broken: no 10 in a row
    assert fb.first_held(t, cond, 1.0) is None


def _descent(rate=10.0, seconds=10.0):
    t = np.arange(0.0, seconds, 1.0 / rate)
    n = t.size
    outputs = np.tile([0.55, 0.55, 0.75, 0.55], (n, 1))  # motor 3 works hardest
    throttle = np.where(t >= 4.0, 0.95, 0.5)
    climb = np.where(t >= 5.0, -0.5, 0.2)
    zeros = np.zeros(n)
    return t, outputs, throttle, zeros, zeros, climb, zeros


def test_thrust_loss_check_fires_after_one_second_of_level_high_throttle_descent():
    t, u, thr, roll, pitch, climb, err = _descent()
    r = fb.thrust_loss_check(t, u, thr, roll, pitch, climb, err)
    # every condition holds from t = 5.0 s: the 10th sample of the run (1 s) is t = 5.9 s
    assert r.triggered and r.first_s == pytest.approx(5.9) and r.motor == 3
    assert r.n_triggers == 5  # 5.0..9.9 s: 50 samples, the counter restarting after each 10
    assert r.conditions["descending"] == pytest.approx(0.5)
    assert r.conditions["all at once"] == pytest.approx(0.5)


def test_thrust_loss_check_needs_each_condition():
    t, u, thr, roll, pitch, climb, err = _descent()
    assert not fb.thrust_loss_check(t, u, thr, roll, pitch, np.abs(climb), err).triggered  # climbing
    assert not fb.thrust_loss_check(t, u, thr, roll + 20.0, pitch, climb, err).triggered    # tilted target
    assert not fb.thrust_loss_check(t, u, thr, roll, pitch, climb, err + 35.0).triggered    # control lost
    low = np.full(t.size, 0.5)
    assert not fb.thrust_loss_check(t, u, low, roll, pitch, climb, err).triggered           # throttle 0.5
    pinned = u.copy()
    pinned[:, 2] = 1.0  # ... unless a motor sits at its maximum (the mixer's throttle limit)
    r = fb.thrust_loss_check(t, pinned, low, roll, pitch, climb, err)
    assert r.triggered and r.motor == 3 and r.first_s == pytest.approx(5.9)
    assert not fb.thrust_loss_check(t, pinned, np.full(t.size, 0.2), roll, pitch, climb, err).triggered  # < 0.25


def test_filtered_outputs_is_the_first_order_filter():
    t = np.arange(0.0, 2.0, 0.1)
    u = np.zeros((t.size, 2))
    u[1:, 0] = 1.0
    f = fb.filtered_outputs(t, u)
    a = 0.1 / (0.1 + fb.MOTOR_FILTER_S)
    assert f[1:, 0] == pytest.approx(1.0 - (1.0 - a) ** np.arange(1, t.size))
    assert np.all(f[:, 1] == 0.0)


def test_motor_current_check_flags_the_motor_whose_current_falls_below_its_thrust():
    t = np.arange(0.0, 6.0, 0.01)
    thrust = np.full((t.size, 4), 0.5)
    current = 1.0 + 15.0 * thrust  # the SITL ESC model: never below 2 A x thrust
    current[t >= 3.0, 1] = 0.1
    flagged = fb.motor_current_check(t, thrust, current)
    assert list(flagged) == [2] and flagged[2] == pytest.approx(3.09)  # 10 samples = 100 ms
    current[:, 1] = 0.0  # an ESC that never reports current is never judged
    assert fb.motor_current_check(t, thrust, current) == {}
    idle = np.full((t.size, 4), 0.1)  # below FD_ACT_MOT_THR
    assert fb.motor_current_check(t, idle, np.full((t.size, 4), 0.05)) == {}
