"""Verdicts that more healthy flights only sharpen: every training subset of the shared healthy flights,
an unusual training flight named and left out, training logs of different rates resampled."""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
import pytest
from tests.shared_data import DATA, shared_log

CUT = "ardupilot_cutprop"
GOOD = ("hover_good_prop_1.BIN", "hover_good_prop_2.BIN", "straight_good_prop_1.BIN", "straight_good_prop_2.BIN")
CUTS = ("hover_10mm_cut_1.BIN", "hover_25mm_cut_1.BIN", "straight_25mm_cut_1.BIN")
needs_cut = pytest.mark.skipif(not (DATA / CUT).is_dir(), reason="needs ../shared/data/ardupilot_cutprop")
needs_rfly = pytest.mark.skipif(not (DATA / "rflymad").is_dir(), reason="needs ../shared/data/rflymad")


def _log(name):
    return shared_log(f"{CUT}/{name}")


def _edited(name, how):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from flight_subsets import edited

    return edited(_log(name), how)


@pytest.fixture(scope="module")
def motors():
    """(subset -> {log: (status, motors named)}) for every non-empty subset of the four healthy flights."""
    from quadfdd.flight.model import FlightFDD

    out = {}
    for k in range(1, len(GOOD) + 1):
        for subset in itertools.combinations(GOOD, k):
            model = FlightFDD().fit([_log(n) for n in subset])
            out[subset] = {}
            for n in GOOD + CUTS:
                s = model.diagnose(_log(n))
                out[subset][n] = (s.status, tuple(s.components), s.evidence, s.reason, s.likeliest)
    return out


@pytest.fixture(scope="module")
def verdicts(motors):
    return {subset: {n: v[0] for n, v in logs.items()} for subset, logs in motors.items()}


def _manoeuvre(name):
    return name.split("_", 1)[0]


@needs_cut
def test_adding_a_healthy_flight_of_a_flown_manoeuvre_never_loses_a_cut_nor_flags_a_healthy_flight(verdicts):
    # every subset S and S + one healthy flight of a manoeuvre S already holds (hover, straight, and their
    # union): a cut S finds stays found, a healthy flight of a trained manoeuvre S calls `no fault` is not
    # made `fault` (a flight of a manoeuvre the model never saw is the README's documented limitation)
    checked, bad = 0, []
    for small in verdicts:
        for extra in GOOD:
            if extra in small or _manoeuvre(extra) not in {_manoeuvre(n) for n in small}:
                continue
            big = tuple(n for n in GOOD if n in small or n == extra)
            for name in GOOD + CUTS:
                a, b = verdicts[small][name], verdicts[big][name]
                if name in CUTS and a == "fault" and b != "fault":
                    bad.append((small, extra, name, a, b))
                same = _manoeuvre(name) in {_manoeuvre(n) for n in small}
                if name in GOOD and name not in big and same and a == "no fault" and b == "fault":
                    bad.append((small, extra, name, a, b))
                checked += 1
    assert checked >= 7 * 10 and not bad, bad


@needs_cut
def test_adding_any_healthy_flight_never_makes_a_healthy_flight_a_fault(verdicts):
    # of either manoeuvre, to any subset: more healthy flights never turn `no fault` into `fault` (what a
    # flight of a manoeuvre the subset did not hold may still lose is the 10 mm cut the README names)
    bad = [(small, extra, name) for small in verdicts for extra in GOOD if extra not in small
           for name in GOOD if name not in small and name != extra
           and verdicts[small][name] == "no fault"
           and verdicts[tuple(n for n in GOOD if n in small or n == extra)][name] == "fault"]
    assert not bad, bad


@needs_cut
def test_a_flight_of_a_new_manoeuvre_loses_only_what_the_other_session_alone_found(verdicts):
    # S + a healthy flight of a manoeuvre S lacks: a cut S finds is lost only when S is of the other session's
    # manoeuvre (straight-line flights scoring the hover 10 mm cut), never a cut of S's own manoeuvre
    lost = []
    for small in verdicts:
        own = {_manoeuvre(n) for n in small}
        for extra in GOOD:
            if extra in small or _manoeuvre(extra) in own:
                continue
            big = tuple(n for n in GOOD if n in small or n == extra)
            lost += [(small, extra, c) for c in CUTS if verdicts[small][c] == "fault" and verdicts[big][c] != "fault"]
    assert all(c == "hover_10mm_cut_1.BIN" and own == {"straight"} for (s, _, c) in lost
               for own in [{_manoeuvre(n) for n in s}]), lost


@needs_cut
def test_no_model_of_a_manoeuvre_calls_a_healthy_flight_of_it_a_fault(verdicts):
    flagged = [(s, n) for s, v in verdicts.items() for n in GOOD
               if n not in s and _manoeuvre(n) in {_manoeuvre(x) for x in s} and v[n] == "fault"]
    assert not flagged


@needs_cut
def test_every_model_of_every_subset_names_the_25mm_cuts_motor_alone(motors):
    for subset, v in motors.items():
        for cut in ("hover_25mm_cut_1.BIN", "straight_25mm_cut_1.BIN"):
            assert v[cut][:2] == ("fault", (1,)), (subset, cut, v[cut][:2])


@needs_cut
def test_a_cut_below_the_motor_limits_states_its_likeliest_motor_in_every_hover_model(motors):
    # the 10 mm cut: no motor passes its limit in a hover model; the verdict states the likeliest motor and
    # how many healthy spreads its evidence lies above its healthy mean, also in an inconclusive reason
    for subset, v in motors.items():
        if {_manoeuvre(n) for n in subset} != {"hover"}:
            continue
        status, named, evidence, reason, _ = v["hover_10mm_cut_1.BIN"]
        assert status != "fault" and not named
        line = next(e for e in evidence if e.startswith("the likeliest motor is "))
        assert "healthy spreads" in line and "naming it at the budget needs" in line
        assert status != "inconclusive" or line in reason


@needs_cut
def test_every_verdict_states_its_likeliest_motor_with_the_chance_a_healthy_level_reaches_it(motors):
    # named or not: the 25 mm cuts' motor 1 far out of the healthy levels, the 10 mm cut's motor 4 the likeliest
    # under every model, each chance the Student t tail of its distance, motors ranked by that distance
    for subset, v in motors.items():
        for cut, motor in (("hover_25mm_cut_1.BIN", 1), ("straight_25mm_cut_1.BIN", 1), ("hover_10mm_cut_1.BIN", 4)):
            likely = v[cut][4]
            assert likely["motor"] == motor, (subset, cut, likely)
            assert likely["level_spreads"] == max(m["level_spreads"] for m in likely["motors"])
            assert [m["motor"] for m in likely["motors"]] == [1, 2, 3, 4]
            if motor == 1:
                assert likely["healthy_probability"] < 1e-3 and likely["level"] > likely["level_limit"], (subset, cut)
            probs = sorted(likely["motors"], key=lambda m: m["level_spreads"])
            assert [m["healthy_probability"] for m in probs] == sorted((m["healthy_probability"] for m in probs),
                                                                       reverse=True)
        for n in GOOD:  # a healthy flight's likeliest motor stays under the level naming needs
            assert v[n][4]["level"] < v[n][4]["level_limit"], (subset, n, v[n][4])


def test_a_likeliest_motor_is_the_one_most_level_spreads_out_with_its_student_t_tail():
    from quadfdd.fdd.motor_evidence import LEVEL_PRIOR_DF, likeliest_motor
    from quadfdd.monitoring.limits import t_tail

    r = {"mean": 0.02, "within_sd": 0.02, "between_sd": 0.02, "n_flights": 2, "window_s": 5.0, "within_df": 20,
         "share_per_minute": 0.001}
    out = likeliest_motor({1: 0.03, 2: 0.09, 3: 0.0}, {1: r, "2": r, 3: r}, 60.0)
    assert out["motor"] == 2 and [m["motor"] for m in out["motors"]] == [1, 2, 3]
    spread = (0.02 ** 2 * 5.0 / 60.0 + 0.02 ** 2 * 1.5) ** 0.5
    assert out["level_spreads"] == pytest.approx((0.09 - 0.02) / spread)
    nu = (0.02 ** 2 * 5.0 / 60.0 + 0.02 ** 2 * 1.5) ** 2 / ((0.02 ** 2 * 5.0 / 60.0) ** 2 / 20 + (0.02 ** 2 * 1.5) ** 2 / (LEVEL_PRIOR_DF + 1))
    assert out["healthy_probability"] == pytest.approx(float(t_tail(out["level_spreads"], nu)))
    assert likeliest_motor({}, {1: r}, 60.0) is None and likeliest_motor({1: 0.1}, None, 60.0) is None
    # motors keyed as text (a loaded model's calibration), a level that is not finite, a motor not calibrated
    assert likeliest_motor({"1": 0.03, 2: float("nan"), 5: 0.5}, {"1": r, 2: r}, 60.0)["motor"] == 1


def test_each_motors_level_spread_over_the_flight_is_computed_once_and_gives_the_same_likeliest(monkeypatch):
    import quadfdd.fdd.motor_evidence as me

    r = {"mean": 0.02, "within_sd": 0.02, "between_sd": 0.02, "n_flights": 2, "window_s": 5.0, "within_df": 20,
         "share_per_minute": 0.001, "limit": 0.08, "z": 3.0}
    levels, cal = {1: 0.03, 2: 0.09, 3: 0.0, 4: float("nan")}, {c: dict(r, mean=0.01 * c) for c in (1, 2, 3, 4)}
    want = me.likeliest_motor(levels, cal, 60.0)
    line = me.likeliest({2: (1.2, 3.0), 1: (0.5, 2.0)}, cal, 5.0, levels, 60.0)
    calls = []
    spread = me.level_spread
    monkeypatch.setattr(me, "level_spread", lambda r, s: calls.append(s) or spread(r, s))
    of = me.flight_levels_of(levels, cal, 60.0)
    assert calls == [60.0] * 4                                   # one per motor, not one per use
    assert me.likeliest_motor(levels, cal, 60.0, of) == want
    assert me.likeliest({2: (1.2, 3.0), 1: (0.5, 2.0)}, cal, 5.0, levels, 60.0, of) == line
    assert calls == [60.0] * 4 + [5.0]                           # the window's spread of the likeliest, nothing else
    assert "its level over the 60 s scored, 9.0 % of thrust" in line


@pytest.fixture(scope="module")
def straight_pair():
    from quadfdd.flight.model import FlightFDD

    return FlightFDD().fit([_log("straight_good_prop_1.BIN"), _log("straight_good_prop_2.BIN")])


@needs_cut
@pytest.mark.parametrize("how, variable", [("heading", "psi"), ("trim", "V")])
def test_an_unusual_training_flight_is_named_with_its_evidence_and_left_out(straight_pair, how, variable):
    from quadfdd.flight.model import FlightFDD

    odd = _edited("straight_good_prop_1.BIN", how)
    model = FlightFDD().fit([_log("straight_good_prop_1.BIN"), _log("straight_good_prop_2.BIN"), odd])
    name = odd.meta["source"]
    assert model.left_out_ == [name]
    note = next(n for n in model.notes_ if n.startswith(f"training flight {name} is unusual"))
    moved = note.split("moved most (in the others' standard deviations): ")[1]
    assert moved.startswith(variable) and "left out of the model" in note
    # left out: the model is the one of the other two flights (the same limits, the same verdicts)
    assert [p["source"] for p in model.trained_on_] == [p["source"] for p in straight_pair.trained_on_]
    for r in ("fast", "slow", "motor"):
        assert model.fdd_.calibration_["rules"][r]["scale"] == straight_pair.fdd_.calibration_["rules"][r]["scale"]
    for n in CUTS:
        assert model.diagnose(_log(n)).status == straight_pair.diagnose(_log(n)).status


@needs_cut
def test_keep_unusual_keeps_the_flight_and_says_so():
    from quadfdd.flight.model import FlightFDD

    odd = _edited("straight_good_prop_1.BIN", "heading")
    model = FlightFDD(keep_unusual=True).fit([_log("straight_good_prop_1.BIN"), _log("straight_good_prop_2.BIN"), odd])
    assert model.left_out_ == [] and len(model.trained_on_) == 3
    assert any("is unusual" in n and "kept in the model" in n for n in model.notes_)


def test_a_flight_is_unusual_only_beyond_the_others_spread_and_the_block_spread():
    from quadfdd.fdd.budget.between_flights import unusual_flights

    # three flights: one 5 block spreads above two that agree closely
    assert unusual_flights({0: 0.05, 1: 0.08, 2: 2.5}, floor=0.4) == [2]
    # two flights that happen to agree closely do not make a third, within the block spread, unusual
    assert unusual_flights({0: 0.05, 1: 0.08, 2: 0.3}, floor=0.4) == []
    # with two flights nothing tells which is unusual
    assert unusual_flights({0: 0.0, 1: 9.0}, floor=0.1) == []


def test_the_new_flight_offset_is_the_usual_flights_mean_and_spread_with_its_floor():
    from quadfdd.fdd.budget.between_flights import new_flight

    assert new_flight([], 0.2) == (0.0, 0.2)
    m, tau = new_flight([0.1, 0.3, 0.5], 0.05)
    assert m == pytest.approx(0.3) and tau == pytest.approx(np.std([0.1, 0.3, 0.5], ddof=1))
    assert new_flight([0.2, 0.2], 0.05)[1] == 0.05      # agreeing by chance is not a zero spread
    assert new_flight([-0.4, -0.2], 0.0)[0] == 0.0      # never closer to a model it was left out of


def test_a_resampled_log_interpolates_its_signals_and_holds_its_flags():
    import pandas as pd

    from quadfdd.logs.flight_log import FlightLog
    from quadfdd.vehicle.airframe import quad_x

    t = np.arange(0, 2.0 + 1e-9, 1 / 200)
    frame = pd.DataFrame({"t": t, "phi": 0.5 * t, "armed": t >= 0.5, "repaired": (t > 1.027) & (t < 1.032)})
    log = FlightLog(frame, {"source": "x.ulg", "rate_hz": 200.0, "notes": []}, quad_x())
    out = log.resampled(30.0)
    grid = np.arange(0, 2.0 + 1e-9, 1 / 30)
    assert out.meta["rate_hz"] == 30.0 and len(out.frame) == len(grid)
    assert np.allclose(out.frame["phi"], 0.5 * grid)
    assert (out.frame["armed"].to_numpy() == (grid >= 0.5 - 1e-12)).all()
    # a grid row interpolated from a repaired sample is repaired; one between two measured samples is not
    assert out.frame["repaired"].sum() == 1 and out.meta["n_repaired"] == 1
    assert "resampled from 200 Hz to 30 Hz" in out.meta["notes"][-1]


@needs_rfly
def test_training_logs_of_different_rates_are_resampled_to_the_lowest_not_refused():
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    paths = [DATA / "rflymad" / n for n in ("TestCase_1_2000000000.ulg", "TestCase_3_2000000002.ulg")]
    logs = [read_log(p).before_onset(1.0) for p in paths]
    rates = sorted(float(log.meta["rate_hz"]) for log in logs)
    assert rates[0] != rates[1]
    model = FlightFDD().fit(logs)
    assert model.rate_hz_ == rates[0]
    assert any(n.startswith("the training logs differ in rate") and f"to the lowest, {rates[0]:g} Hz" in n
               for n in model.notes_)


def test_each_simulated_minute_takes_its_flight_offset_in_the_compiled_loop_and_the_filters_alike():
    from scipy.signal import lfilter

    from quadfdd.fdd.budget import ar_simulation

    rng = np.random.default_rng(1)
    per_minute, phi = 120, np.array([0.7, 0.1])
    e = rng.standard_normal(per_minute * 12 + 300)
    offsets = rng.normal(0.5, 0.4, 12)
    y = 0.2 + lfilter([1.0], [1.0, -0.7, -0.1], e)[300:] + np.repeat(offsets, per_minute)
    for k, window in ((3, None), (0, 50)):
        want = ar_simulation.minute_peaks(y, per_minute, k, window, None if window is None else 2.0)
        ar = {"phi": phi, "mean": 0.2, "residuals": e}
        kernels = ar_simulation._compiled()
        if kernels is not None:
            got = kernels.ar_minute_peaks(e, phi, 0.2, offsets, 300, per_minute, k, window or 0,
                                          2.0 if window else np.inf)
            np.testing.assert_allclose(got, want, rtol=1e-12)
        # through simulate_peaks (residuals redrawn from its rng): an offset of +1 everywhere multiplies a
        # persistent level by e, exactly
        base = ar_simulation.simulate_peaks(ar, 12, per_minute, 3, None, np.random.default_rng(5))
        up = ar_simulation.simulate_peaks(ar, 12, per_minute, 3, None, np.random.default_rng(5),
                                          offsets=np.ones(12))
        np.testing.assert_allclose(up, base * np.e, rtol=1e-12)


@needs_cut
@pytest.mark.parametrize("how", ["heading", "trim"])
def test_a_departure_no_motor_explains_is_not_a_motor_fault(straight_pair, how):
    # the heading offset moves the angles, the trim shift every motor's command together: the detection
    # rules alarm, no motor's own loss moves, so the verdict names no motor and says what departed
    s = straight_pair.diagnose(_edited("straight_good_prop_1.BIN", how))
    assert s.status == "inconclusive" and s.components == []
    assert "no motor's own evidence passes its calibrated limit" in s.reason and "not a motor fault" in s.reason


@needs_cut
def test_the_named_motor_is_the_strongest_own_evidence_and_episodes_keep_theirs(straight_pair):
    s = straight_pair.diagnose(_log("hover_25mm_cut_1.BIN"))
    assert s.status == "fault" and s.components == [1]
    line = next(e for e in s.evidence if e.startswith("motors' own evidence"))
    assert line.split("calibrated limit: ", 1)[1].startswith("motor 1 ")     # strongest first
    for e in s.episodes:
        if e.rule == "motor":
            assert e.explanation["components"] == [1]


@needs_rfly
def test_an_uncalibrated_model_names_motors_only_for_a_loss_of_control():
    from quadfdd.flight.model import diagnose_log

    s = diagnose_log(DATA / "rflymad" / "TestCase_1_2000000000.ulg", train_seconds=10)
    assert s.loss_of_control is not None and s.status == "fault"
    assert s.components == list(s.loss_of_control.components)


def test_below_its_limit_the_likeliest_motor_is_stated_with_its_distance_in_healthy_spreads():
    from quadfdd.fdd.motor_evidence import likeliest

    cal = {"4": {"limit": 0.2, "mean": 0.02, "within_sd": 0.03, "between_sd": 0.03, "z": 3.8, "n_flights": 2},
           "1": {"limit": 0.1, "mean": 0.01, "within_sd": 0.02, "between_sd": 0.02, "z": 3.8, "n_flights": 2}}
    # motor 4 at half its limit: a loss of 10 %, (0.10 - 0.02) / sqrt(0.03² + 0.03² 1.5) = 1.69 spreads
    line = likeliest({4: (0.5, 70.0), 1: (0.2, 5.0)}, cal, 5.0)
    assert line.startswith("the likeliest motor is 4: its 5 s mean loss peaked at 10.0 %")
    assert "1.7 healthy spreads (4.7 %)" in line and "naming it at the budget needs 3.8" in line
    assert likeliest({4: (0.5, 70.0)}, None, 5.0) is None and likeliest({}, cal, 5.0) is None


@needs_cut
def test_no_model_calls_a_healthy_flight_of_the_other_manoeuvre_a_fault(motors):
    # a model of the straight-line flights (another session) sees the hover flights' motor 4 loaded for a
    # stretch: its 5 s mean passes its limit, its level over the rest of the flight stays within what a
    # healthy flight's stretch that long shows, so no motor is named
    flagged = [(s, n) for s, v in motors.items() for n in GOOD if n not in s and v[n][0] == "fault"]
    assert not flagged
    status, named, evidence, reason, _ = motors[("straight_good_prop_1.BIN",)]["hover_good_prop_2.BIN"]
    assert status == "inconclusive" and not named
    line = next(e for e in evidence if e.startswith("motor 4: its mean loss from its first passing"))
    assert "stays below" in line and "not a persistent loss" in line
    assert "persistently" in reason


def test_a_level_limit_is_a_t_quantile_of_the_within_and_between_flight_spreads(monkeypatch):
    from scipy import stats

    import quadfdd.fdd.motor_evidence as me

    r = {"mean": 0.01, "within_sd": 0.02, "between_sd": 0.03, "n_flights": 2, "window_s": 5.0, "within_df": 20,
         "share_per_minute": 0.001}
    monkeypatch.setattr(me, "LEVEL_PRIOR_DF", 8.0)
    lim, spread, q = me.level_limit(r, 50.0, 120.0)
    a, b = 0.02 ** 2 * 5.0 / 50.0, 0.03 ** 2 * 1.5  # the window's spread shrinks over 10 windows, the flights' not
    nu = (a + b) ** 2 / (a ** 2 / 20 + b ** 2 / (8.0 + 1))
    assert spread == pytest.approx(np.sqrt(a + b)) and q == pytest.approx(stats.t.isf(0.002, nu))
    assert lim == pytest.approx(0.01 + q * spread)
    short, _, _ = me.level_limit(r, 5.0, 120.0)          # a stretch of one window: the window's whole spread
    assert short > lim
    monkeypatch.setattr(me, "LEVEL_PRIOR_DF", None)       # the floor known exactly: nearer a normal quantile
    assert me.level_limit(r, 50.0, 120.0)[2] < q
    many = dict(r, n_flights=30)                         # more flights: the spread is better known
    monkeypatch.setattr(me, "LEVEL_PRIOR_DF", 8.0)
    assert me.level_limit(many, 50.0, 120.0)[2] < q


def test_a_motors_level_runs_from_its_first_passing_to_the_last_sample():
    import quadfdd.fdd.motor_evidence as me
    from quadfdd.fdd.rules import RuleLimits
    from quadfdd.flight.scoring.episodes import FlightRules

    rules = FlightRules(RuleLimits(fast=1.0, slow=None, motor=None, motors=((1, 0.1), (4, 0.1))), 2, 0.5, 5.0, True,
                        motor_names=["front right", "rear left", "front left", "rear right"])
    t = np.arange(40) * 0.5
    own = {1: np.full(40, 0.05), 4: np.r_[np.full(16, 0.05), np.full(12, 0.3), np.full(12, 0.0)]}
    rules.run(t[:20], np.zeros(20), None, {c: v[:20] for c, v in own.items()})
    rules.run(t[20:], np.zeros(20), None, {c: v[20:] for c, v in own.items()})
    levels = rules.motor_levels
    assert list(levels) == [4]                                   # motor 1 never passed its limit
    mean4 = np.convolve(own[4], np.ones(10) / 10)[:40]           # the 5 s trailing mean at 2 Hz
    first = int(np.argmax(mean4 > 0.1))
    assert levels[4][1] == t[first] and levels[4][0] == pytest.approx(mean4[first:].mean())
    cal = {"4": {"mean": 0.01, "within_sd": 0.02, "between_sd": 0.02, "n_flights": 2, "window_s": 5.0,
                 "within_df": 20, "share_per_minute": 0.001}}
    level, stretch, lim, _, passed = me.persistent(levels, cal, (0.0, 19.5))[4]
    assert stretch == pytest.approx(19.5 - t[first] + 5.0) and passed == (level > lim)
    assert me.persistent(levels, cal, (0.0, t[first] + 1.0)) == {}   # under two windows: no veto yet


@needs_cut
@needs_rfly
def test_training_logs_of_two_autopilots_are_said_to_be_two_vehicles():
    """An ArduPilot flight and a PX4 one trained together: the fit's failure (or its notes) says they are
    of different vehicles, the logs named by autopilot; logs of one autopilot draw no such note."""
    from quadfdd.core.errors import QuadfddError
    from quadfdd.flight.model import FlightFDD
    from quadfdd.flight.training_flights import mixed_vehicles

    ardupilot, px4 = _log(GOOD[0]), shared_log("rflymad/TestCase_1_2000000000.ulg")
    try:  # these two fail in the envelope today; a fit that succeeds must carry the note instead
        said = " ".join(FlightFDD().fit([ardupilot, px4]).notes_)
    except QuadfddError as exc:
        said = str(exc)
    assert "different autopilots (ArduPilot: hover_good_prop_1.BIN; PX4: TestCase_1_2000000000.ulg), so from " \
           "different vehicles" in said, said
    assert mixed_vehicles([ardupilot, _log(GOOD[1])]) == []
    assert mixed_vehicles([px4, ardupilot])[0].startswith("the training logs come from different autopilots")
