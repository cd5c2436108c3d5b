"""Frozen or impossible signals are a finding of the verdict: the plausibility check (`quadfdd.flight.scoring.
plausibility`) on its own, then on a healthy shared flight whose attitude and rates freeze, turn to zero,
whose motor commands turn identical, or whose motor 1 is pinned at its maximum or minimum from 40 s on
(`dataflash_edit`): a fault from the finding (a sensor or logging fault, or motor 1 at its maximum),
the same offline and fed sample by sample as live."""

from __future__ import annotations

import numpy as np
import pytest

from dataflash_edit import DataFlashLog
from quadfdd.flight.scoring.plausibility import FROZEN_S, PINNED_S, SENSOR, SignalCheck
from shared_data import DATA

CUT = DATA / "ardupilot_cutprop"
DT = 0.02


def _signals(seed=0, n=1000):
    rng = np.random.default_rng(seed)
    return (np.arange(n) * DT, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), 0.5 + 0.01 * rng.normal(size=(n, 4)))


def _found(chunks, t, angles, rates, u, measured=None):
    check = SignalCheck(4, DT, ["a", "b", "c", "d"])
    measured = np.ones(t.size, dtype=bool) if measured is None else measured
    out = []
    for a, b in chunks:
        out += check.update(t[a:b], angles[a:b], rates[a:b], u[a:b], measured[a:b])
    return [(e.explanation["kind"], e.start_s, e.confirmed_s, e.explanation["components"]) for e in out]


def test_noise_is_plausible_and_each_kind_is_found_when_it_has_lasted():
    t, angles, rates, u = _signals()
    assert _found([(0, t.size)], t, angles, rates, u) == []
    angles[600:], rates[100:250] = angles[600], 0.0
    u[300:500, 0] = 1.0
    u[700:900, 2] = 0.0
    u[920:, :] = 0.4
    found = _found([(0, t.size)], t, angles, rates, u)
    assert [f[0] for f in found] == ["frozen rates", "motor at maximum", "frozen attitude", "motor at minimum"]
    assert found[0][1:3] == (t[100], pytest.approx(t[100] + FROZEN_S))
    assert found[1][1:] == (t[300], pytest.approx(t[300] + PINNED_S), [1])
    assert found[3][3] == []  # a motor at its minimum in flight: the log contradicts itself, no motor named
    # identical commands for 1.6 s only (80 samples): not yet a finding


def test_the_findings_do_not_depend_on_how_the_samples_are_fed():
    t, angles, rates, u = _signals(1)
    angles[400:], u[100:400, 1] = angles[400], 1.0
    whole = _found([(0, t.size)], t, angles, rates, u)
    cuts = np.sort(np.random.default_rng(2).choice(np.arange(1, t.size), 40, replace=False))
    chunked = _found(list(zip(np.r_[0, cuts], np.r_[cuts, t.size])), t, angles, rates, u)
    single = _found([(i, i + 1) for i in range(t.size)], t, angles, rates, u)
    assert whole == chunked == single and len(whole) == 2


def test_repaired_rows_and_gaps_start_the_runs_afresh():
    t, angles, rates, u = _signals(3)
    angles[100:400] = angles[100]  # frozen for 6 s, but a repaired row every 1.5 s
    measured = np.ones(t.size, dtype=bool)
    measured[175::75] = False
    assert _found([(0, t.size)], t, angles, rates, u, measured) == []
    t, angles, rates, u = _signals(3)
    angles[100:300] = angles[100]  # frozen for 4 s, but a 10 s gap (the vehicle landed) in the middle
    assert len(_found([(0, t.size)], t, angles, rates, u)) == 1
    t = t + np.where(np.arange(t.size) >= 200, 10.0, 0.0)
    assert _found([(0, t.size)], t, angles, rates, u) == []


# ------------------------------------------------------------------------------ on a shared flight
@pytest.fixture(scope="module")
def model():
    if not (CUT / "hover_good_prop_1.BIN").is_file():
        pytest.skip("../shared/data is absent")
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    return FlightFDD().fit([read_log(CUT / "hover_good_prop_1.BIN")])


def _pwm_range(log):
    params = {m["Name"].rstrip(b"\0").decode(): m["Value"] for m in log.values("PARM")}
    if params.get("MOT_PWM_MIN", 0) > 0:
        return params["MOT_PWM_MIN"], params["MOT_PWM_MAX"]
    return params["RC3_MIN"], params["RC3_MAX"]


def _mutated(tmp_path, what):
    log = DataFlashLog((CUT / "hover_good_prop_2.BIN").read_bytes())
    start = log.values("ATT")[0]["TimeUS"] + 40_000_000  # 40 s into the log: mid-hover
    lo, hi = _pwm_range(log)
    frozen = {}

    def after(change):
        def edit(m):
            return change(m) if m["TimeUS"] >= start else m
        return edit

    def freeze(m, cols):
        frozen.setdefault(tuple(cols), {c: m[c] for c in cols})
        return {**m, **frozen[tuple(cols)]}

    if what in ("frozen", "zero"):
        for name, cols in (("ATT", ("Roll", "Pitch", "Yaw")), ("RATE", ("R", "P", "Y"))):
            log.edit(name, after(lambda m, cols=cols: freeze(m, cols) if what == "frozen" else
                                 {**m, **{c: 0 for c in cols}}))
    elif what == "identical":
        log.edit("RCOU", after(lambda m: {**m, **{f"C{i}": m["C1"] for i in range(2, 5)}}))
    else:
        log.edit("RCOU", after(lambda m: {**m, "C1": int(hi if what == "max" else lo)}))
    path = tmp_path / f"{what}.BIN"
    path.write_bytes(log.to_bytes())
    return path


@pytest.mark.parametrize("what, component_type, components", [
    ("frozen", SENSOR, []), ("zero", SENSOR, []), ("identical", SENSOR, []), ("max", "motor", [1]),
    ("min", SENSOR, [])])
def test_a_healthy_flight_with_implausible_signals_is_a_finding_offline_and_live(tmp_path, model, what,
                                                                                  component_type, components):
    from quadfdd.flight.live import LiveMonitor
    from quadfdd.logs.read import read_log

    log = read_log(_mutated(tmp_path, what), rate_hz=model.rate_hz_)
    offline = model.diagnose(log)
    assert offline.status == "fault" and offline.first_rule == "plausibility", offline.verdict
    assert (offline.component_type, offline.components) == (component_type, components)
    t0 = log.frame["t"].iloc[0]
    assert 40.0 + t0 <= offline.first_alarm_s <= 40.0 + t0 + 0.2  # the run starts at the first frozen row
    assert offline.verdict.startswith("fault in channel(s)" if what == "max" else "fault: implausible signals")
    mon = LiveMonitor(model)
    for rec in log.frame.to_dict("records"):
        mon.update(rec)
    live = mon.summary()
    assert (live["status"], live["components"], live["first_rule"]) == ("fault", components, "plausibility")
    assert [e["start_s"] for e in live["episodes"]] == [e.start_s for e in offline.episodes]
