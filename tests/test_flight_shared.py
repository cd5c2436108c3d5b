"""What "working" means on the shared real logs; skipped when ../shared/data is absent."""

from __future__ import annotations

import pytest

from shared_data import DATA

pytest.importorskip("pyulog")
pytest.importorskip("pymavlink")

RFLYMAD = sorted(p.name for p in (DATA / "rflymad").glob("*.ulg")) if (DATA / "rflymad").is_dir() else []
CUTPROP = DATA / "ardupilot_cutprop"


@pytest.mark.skipif(not RFLYMAD, reason="../shared/data/rflymad is absent")
@pytest.mark.parametrize("name", RFLYMAD)
def test_rflymad_motor1_loss_is_detected_after_onset_and_names_motor_1(name):
    """The checks on each log trained on its own first 10 s. Ten seconds of healthy flight cannot
    calibrate 0.01 false alarms per minute: the verdict says inconclusive, with how much is needed, unless
    the vehicle loses control (then it is a fault). The alarm episode at the onset names motor 1 alone
    (explained over its first `EXPLAIN_S`)."""
    from quadfdd.flight.log_score import EARLY_ALARM_S
    from quadfdd.flight.model import diagnose_log

    s = diagnose_log(DATA / "rflymad" / name, train_seconds=10.0)
    assert s.onset_s is not None
    assert s.detected_after_onset and -EARLY_ALARM_S <= s.delay_s < 1.0
    assert s.pre_onset_alarm_share is not None and s.pre_onset_alarm_share < 0.1
    if s.loss_of_control is not None:  # the most severe fault is the clearest verdict, calibrated or not
        assert s.status == "fault" and s.loss_of_control["t"] > s.onset_s
    else:
        assert s.status == "inconclusive" and "at least 6" in s.reason and "30 s" in s.reason
    assert 1 in s.components_after_onset, s.evidence


@pytest.mark.skipif(len(RFLYMAD) < 6, reason="../shared/data/rflymad is absent")
@pytest.mark.parametrize("kind", ["_1000", "_2000"])
def test_rflymad_one_vehicle_calibrated_on_the_other_logs_says_fault_motor_1(kind):
    """The same vehicle's other logs (their flight before the onset) calibrate the budget: each log then
    gets `fault` naming motor 1, detected within 0.5 s of the label, no false alarm before it."""
    from quadfdd.flight.log_score import EARLY_ALARM_S
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    names = [n for n in RFLYMAD if kind in n]
    rate = read_log(DATA / "rflymad" / names[0]).meta["rate_hz"]
    logs = {n: read_log(DATA / "rflymad" / n, rate_hz=rate) for n in names}
    for name, log in logs.items():
        model = FlightFDD().fit([o.before_onset(1.0) for n, o in logs.items() if n != name])
        assert any(n.startswith("false-alarm budget") and "calibrated on" in n for n in model.notes_), model.notes_
        s = model.diagnose(log)
        assert s.status == "fault", (name, s.reason)
        assert s.components == [1], (name, s.evidence)  # motor 1 alone (the trim rule adds motor 3)
        assert s.false_alarm_before_onset is False, name
        assert s.detected_after_onset and -EARLY_ALARM_S <= s.delay_s < 1.0, name


def test_before_onset_keeps_the_healthy_rows_and_drops_the_label():
    import numpy as np
    import pandas as pd

    from quadfdd.core.errors import QuadfddError
    from quadfdd.logs.flight_log import FlightLog
    from quadfdd.vehicle.airframe import quad_x

    frame = pd.DataFrame({"t": np.arange(0, 10, 0.5), "V1": 1.0})
    log = FlightLog(frame, {"source": "x", "fault_onset": 6.0, "fault": {"onset_s": 6.0}, "n_samples": 20}, quad_x())
    healthy = log.before_onset(1.0)
    assert healthy.frame["t"].max() == 4.5 and healthy.meta["fault_onset"] is None and healthy.meta["fault"] is None
    assert healthy.meta["n_samples"] == 10 and len(log.frame) == 20   # the original is untouched
    with pytest.raises(QuadfddError, match="no labelled fault onset"):
        healthy.before_onset()


@pytest.fixture(scope="module")
def cutprop_model():
    if not CUTPROP.is_dir():
        pytest.skip("../shared/data/ardupilot_cutprop is absent")
    from quadfdd.flight.model import FlightFDD
    from shared_data import shared_log

    return FlightFDD().fit([shared_log("ardupilot_cutprop/hover_good_prop_1.BIN")])


def test_ardupilot_no_fault_on_good_logs_and_one_motor_on_the_25mm_cut(cutprop_model):
    from quadfdd.flight.fleet import diagnose_fleet

    assert cutprop_model.fdd_.calibration_["status"] == "calibrated"
    names = ["hover_good_prop_1.BIN", "hover_good_prop_2.BIN", "hover_25mm_cut_1.BIN"]
    result = diagnose_fleet([str(CUTPROP / n) for n in names], cutprop_model, executor="serial")
    assert not result.errors
    by = {s["source"]: s for s in result.scores}
    assert by["hover_good_prop_1.BIN"]["status"] == "no fault"
    assert by["hover_good_prop_2.BIN"]["status"] == "no fault"
    cut25 = by["hover_25mm_cut_1.BIN"]
    assert cut25["status"] == "fault" and cut25["components"] == [1]  # the motor that carries the cut
    # from hover, not the landing: the landing descent is trimmed, the alarm is inside the scored hover
    assert any(n.startswith("landing") for n in cut25["notes"]) or cut25["scored_to_s"] < 80
    assert cut25["first_alarm_s"] < cut25["scored_to_s"] - 5.0


def test_ardupilot_trained_on_both_good_logs_finds_the_25mm_cut():
    """Trained on both good logs, every rule's limit sits at or above the plain 99 % limits; the good logs
    stay `no fault` and the 25 mm cut is a fault that names motor 1."""
    if not CUTPROP.is_dir():
        pytest.skip("../shared/data/ardupilot_cutprop is absent")
    from quadfdd.flight.model import FlightFDD
    from shared_data import shared_log

    good = [shared_log(f"ardupilot_cutprop/hover_good_prop_{i}.BIN") for i in (1, 2)]
    model = FlightFDD().fit(good)
    cal = model.fdd_.calibration_
    assert cal["status"] == "calibrated" and cal["slow_s"] == 5.0
    assert {"fast", "slow", "motor"} <= set(cal["rules"])
    # the motor rule's limits are each motor's own (above its healthy mean), not one simulated scale
    simulated = {k: r for k, r in cal["rules"].items() if r.get("method") != "per-motor limits"}
    assert set(simulated) == {"fast", "slow"}
    assert all(r["scale"] >= 1.0 and r["scale"] >= r["observed_max"] for r in simulated.values())
    assert all(m["limit"] > m["mean"] >= 0 for m in cal["motors"].values())
    for log in good:
        assert model.diagnose(log).status == "no fault"
    cut = model.diagnose(shared_log("ardupilot_cutprop/hover_25mm_cut_1.BIN"))
    assert cut.status == "fault" and 1 in cut.components, cut.evidence


def test_trim_effectiveness_points_at_the_cut_propeller(cutprop_model):
    """The trim estimate (commands' steady pattern against the healthy one) of the 25 mm cut names
    motor 1 as the least effective, by more than any healthy flight-to-flight difference seen."""
    import numpy as np

    from quadfdd.flight.prep import monitor_frame, prepare_log
    from quadfdd.logs.read import read_log

    def trim(name):
        log = read_log(CUTPROP / name, rate_hz=cutprop_model.rate_hz_)
        prep = prepare_log(log, cutprop_model.angles_used_, cutprop_model.heading_tau, cutprop_model.segment)
        est = cutprop_model.fdd_.secondary_.effectiveness_.estimate(monitor_frame(prep.frame, 0))
        return est[[f"e_trim{i}" for i in range(1, 5)]].mean().to_numpy()

    cut, good = trim("hover_25mm_cut_1.BIN"), trim("hover_good_prop_2.BIN")
    assert int(np.argmin(cut)) == 0
    assert 1 - cut[0] > 1.5 * np.max(np.abs(1 - good))


def test_px4_sample_reads_segments_and_scores():
    path = DATA / "px4" / "sample_px4_events.ulg"
    if not path.is_file():
        pytest.skip("../shared/data/px4 is absent")
    from quadfdd.flight.model import diagnose_log

    s = diagnose_log(path, train_seconds=4.0)
    assert s.n_scored > 20 and s.onset_s is None and 0 <= s.alarm_rate <= 1
    # the SITL log has ESC rpm, but the causal scorer cannot stream the rotor variables: not fitted, and said so
    assert "rotor" not in s.stages
    assert any(n.startswith("rotor stage absent: is not scored causally") for n in s.notes)


def test_a_model_of_another_vehicle_says_where_each_flew():
    """A PX4 HIL model on an ArduPilot flight scores nothing: the error says the flight never came near the
    model's hover (the voltages of both), not "give a longer flight"."""
    px4, ardu = DATA / "rflymad" / "TestCase_3_2000000002.ulg", CUTPROP / "hover_good_prop_1.BIN"
    if not (px4.is_file() and ardu.is_file()):
        pytest.skip("shared logs not present")
    from quadfdd.core.errors import QuadfddError
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    model = FlightFDD().fit([read_log(px4).before_onset()])
    with pytest.raises(QuadfddError) as err:
        model.diagnose(read_log(ardu, rate_hz=model.rate_hz_))
    said = str(err.value)
    assert "never came near the model's hover" in said and "another vehicle" in said, said
    assert f"hovered at {model.envelope_.throttle_median:.3g} V" in said
    assert "give a longer flight" not in said
