"""The typed verdict of the flight scorer: what `close` gives, how the log's result extends it, and the
limits its rules applied, checked against the monitors' statistics computed here."""

from __future__ import annotations

import numpy as np
import pytest

import flight_sim as fs

pytest.importorskip("pyulog")

from quadfdd.core.jsonutil import jsonable  # noqa: E402
from quadfdd.flight.scoring.verdict import Counts, Episode, Verdict  # noqa: E402


@pytest.fixture(scope="module")
def scored(tmp_path_factory):
    model, log = fs.model_and_faulty(tmp_path_factory.mktemp("verdict"))
    sc = model.scorer()
    sc.update({c: log.frame[c].to_numpy() for c in log.frame.columns})
    sc.close()
    return model, log, sc


def test_the_verdict_is_typed_and_its_counts_add_up(scored):
    model, log, sc = scored
    v = sc.verdict
    assert isinstance(v, Verdict) and isinstance(v.counts, Counts)
    assert v.status == "fault" and v.episodes and all(isinstance(e, Episode) for e in v.episodes)
    c = v.counts
    assert c.seen == len(log.frame) == c.unusable + c.no_setpoint + c.grounded + c.airborne
    # every airborne sample is settling, repaired, outside or scored (a loss of control ends the flight)
    assert c.airborne == c.settling + c.repaired + c.outside + c.scored + (v.loss_of_control is not None)
    assert c.scored == len(sc.series["t"])
    assert [e.start_s for e in v.episodes] == sorted(e.start_s for e in v.episodes)
    assert v.first_alarm_s == v.episodes[0].start_s and v["status"] == v.status  # read by name, as in JSON
    # JSON: dataclasses become objects of their fields
    d = jsonable(v)
    assert d["counts"] == c.to_dict() and d["episodes"][0]["rule"] == v.episodes[0].rule


def test_the_fast_rule_applies_the_monitors_alpha_limits_times_the_calibrated_scale(scored):
    """The detection ratio the scorer kept is T²/T²_α and SPE/SPE_α of the detection monitor, computed
    here from its statistics; the fast rule's episodes start where that ratio over the scale lasts
    `persistence` samples."""
    model, log, sc = scored
    det = model.fdd_.monitors_["detection"]
    scale = model.fdd_.calibration_["scale"]
    assert sc.limits.fast == scale and sc.limits.calibrated
    t2, spe = np.asarray(sc.series["detection_t2"]), np.asarray(sc.series["detection_spe"])
    want = np.maximum(t2 / det.t2_limit_, spe / det.spe_limit_ if det.spe_limit_ > 0 else 0.0)
    np.testing.assert_allclose(sc.series["ratio"], want, rtol=1e-12)
    assert sc.limits.detection_limits(det) == pytest.approx((det.t2_limit_ * scale, det.spe_limit_ * scale))
    k = model.fdd_.alarm.persistence
    t = np.asarray(sc.series["t"])
    over = want > scale
    for e in (e for e in sc.verdict.episodes if e.rule == "fast"):
        i = int(np.searchsorted(t, e.start_s))
        assert over[i:i + k].all() and (i == 0 or not over[i - 1])


def test_the_log_result_is_the_verdict_with_what_the_log_adds(scored):
    model, log, sc = scored
    s = model.diagnose(log)
    assert isinstance(s, Verdict)
    d = s.to_dict()
    for name in ("status", "reason", "first_rule", "components", "channels", "counts", "alarms_per_minute"):
        assert d[name] == jsonable(getattr(sc.verdict, name)), name
    assert [e["start_s"] for e in d["episodes"]] == [e.start_s for e in sc.verdict.episodes]
    assert {"source", "rate_hz", "verdict", "notes", "calibration"} <= set(d)
    assert not {"diagnosis", "frame", "evidence_series"} & set(d)


def test_a_fault_no_channel_explains_reads_without_a_channel_placeholder():
    """A motor rule's fault names its motor and no channel: the verdict line says so, with no '?' in place of one."""
    from quadfdd.fdd.result import Diagnosis

    base = dict(run=0, label=None, detected=True, first_alarm=0, delay=0, stages={}, component_type="motor",
                components=[1], component_names=["motor 1"], status="fault")
    assert Diagnosis(**base).verdict() == "fault; motor fault; components: motor 1"
    assert Diagnosis(**base, channels=["roll"]).verdict() == "fault in channel(s) roll; motor fault; components: motor 1"


def test_a_loss_of_control_is_held_and_its_run_carries_across_calls():
    """`LostControl`: lost from the first sample at which the error has been beyond the limit on every sample
    for the hold; fed in any pieces, the same flags."""
    import math

    import numpy as np

    from quadfdd.flight.scoring.judge import LOSS_OF_CONTROL_HOLD_S, LostControl

    t = np.arange(0.0, 3.0, 0.01)
    roll = np.zeros_like(t)
    roll[(t >= 0.5) & (t < 0.5 + 0.5 * LOSS_OF_CONTROL_HOLD_S)] = math.radians(40)  # too brief
    roll[t >= 1.5] = math.radians(-35)
    angles = np.column_stack([np.zeros_like(t), np.zeros_like(t), roll])
    whole = LostControl().update(t, angles)
    first = int(np.argmax(whole))
    assert whole.any() and t[first] == pytest.approx(1.5 + LOSS_OF_CONTROL_HOLD_S, abs=0.011)
    assert whole[first:].all() and not whole[:first].any()
    for cuts in ([1], [50, 51, 52, 160, 170], list(range(1, 300, 7))):
        run, parts = LostControl(), []
        for a, b in zip([0, *cuts], [*cuts, len(t)]):
            parts.append(run.update(t[a:b], angles[a:b]))
        assert np.array_equal(np.concatenate(parts), whole)
