"""What "working" means on the shared real logs (issue 6); skipped when ../shared/data is absent."""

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
    """Issue 10's checks, as far as they hold. Ten seconds of healthy flight cannot calibrate 0.01 false
    alarms per minute: the verdict says inconclusive, with how much is needed. The alarm episode that
    starts at the onset names motor 1 (among at most two motors); motor 1 alone on the 222-235 Hz
    hardware-in-the-loop logs, where the allocation model explains the angular acceleration. On the
    20 Hz SITL logs only the trim speaks and motor 3 (the other front motor) is named too (README)."""
    from quadfdd.diagnosis.flight import score_log

    s = score_log(DATA / "rflymad" / name, train_seconds=10.0)
    assert s.onset_s is not None
    assert s.detected_after_onset and 0 <= s.delay_s < 1.0
    assert s.false_alarm_rate is not None and s.false_alarm_rate < 0.1
    assert s.status == "inconclusive" and "at least 6" in s.reason and "30 s" in s.reason
    assert s.component_type == "motor"
    assert 1 in s.components_after_onset and len(s.components_after_onset) <= 2, s.evidence
    if s.rate_hz > 200:
        assert s.components_after_onset == [1] and s.components == [1], s.evidence


@pytest.fixture(scope="module")
def cutprop_model():
    if not CUTPROP.is_dir():
        pytest.skip("../shared/data/ardupilot_cutprop is absent")
    from quadfdd.diagnosis.flight import FlightFDD
    from shared_data import shared_log

    return FlightFDD().fit([shared_log("ardupilot_cutprop/hover_good_prop_1.BIN")])


def test_ardupilot_no_fault_on_good_logs_and_one_motor_on_the_25mm_cut(cutprop_model):
    from quadfdd.diagnosis.fleet import score_fleet

    assert cutprop_model.fdd_.calibration_["status"] == "calibrated"
    names = ["hover_good_prop_1.BIN", "hover_good_prop_2.BIN", "hover_25mm_cut_1.BIN"]
    result = score_fleet([str(CUTPROP / n) for n in names], cutprop_model, executor="serial")
    assert not result.errors
    by = {s["source"]: s for s in result.scores}
    assert by["hover_good_prop_1.BIN"]["status"] == "no fault"
    assert by["hover_good_prop_2.BIN"]["status"] == "no fault"
    cut25 = by["hover_25mm_cut_1.BIN"]
    assert cut25["status"] == "fault" and cut25["components"] == [1]  # the motor that carries the cut
    # from hover, not the landing: the landing descent is trimmed, the alarm is inside the scored hover
    assert any(n.startswith("landing") for n in cut25["notes"]) or cut25["scored_to_s"] < 80
    assert cut25["first_alarm_s"] < cut25["scored_to_s"] - 5.0


def test_trim_effectiveness_points_at_the_cut_propeller(cutprop_model):
    """The trim estimate (commands' steady pattern against the healthy one) of the 25 mm cut names
    motor 1 as the least effective, by more than any healthy flight-to-flight difference seen."""
    import numpy as np

    from quadfdd.diagnosis.flight import monitor_frame, prepare_log
    from quadfdd.io.logs import read_log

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
    from quadfdd.diagnosis.flight import score_log

    s = score_log(path, train_seconds=4.0)
    assert s.n_scored > 50 and s.onset_s is None and 0 <= s.alarm_rate <= 1
    assert "rotor" in s.stages  # the SITL log has ESC rpm: the rotor stage exists
