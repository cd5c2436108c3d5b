"""Segment selection and the train / score split, on frames whose analysable part is known by design."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.logs.timeline.segments import STEADY, select_segment, split_train
from shared_data import shared_log, shared_log_names

RATE = 10.0


def flight_frame(duration=60.0, *, arm=(5.0, 55.0), climb=(10.0, 50.0), throttle=0.4, tilt_deg=2.0,
                 upset=None, landed=None):
    """A frame at 10 Hz: armed during `arm`, hover throttle during `climb` (idle 0.05 otherwise),
    constant small tilt, optional `upset` = (start, stop) with 45° roll and 3 rad/s roll rate."""
    t = np.arange(int(duration * RATE) + 1) / RATE
    armed = (t >= arm[0]) & (t < arm[1])
    flying = (t >= climb[0]) & (t < climb[1])
    battery = np.full(t.size, 12.0)
    u = np.where(flying, throttle, 0.05) * armed
    phi = np.full(t.size, np.radians(tilt_deg))
    p = np.zeros(t.size)
    if upset is not None:
        inside = (t >= upset[0]) & (t < upset[1])
        phi[inside], p[inside] = np.radians(45.0), 3.0
    frame = pd.DataFrame({"t": t, "psi": 0.0, "theta": 0.0, "phi": phi, "r": 0.0, "q": 0.0,
                          "p": p, **{f"V{i}": u * battery for i in range(1, 5)}, "battery_v": battery,
                          "armed": armed})
    if landed is not None:
        frame["landed"] = landed(t)
    return frame


def test_segment_is_the_airborne_span_after_skip_start():
    segs = select_segment(flight_frame())
    assert len(segs) == 1
    seg = segs.best
    assert seg.start == pytest.approx(10.0 + 2.0) and seg.stop == pytest.approx(49.9)
    assert seg.steady_seconds == pytest.approx((49.9 - 12.0 + 0.1), abs=1e-9)


def test_thresholds_are_configurable():
    seg = select_segment(flight_frame(), skip_start=5.0, min_throttle=0.5 * 0.4).best
    assert seg.start == pytest.approx(15.0)
    with pytest.raises(QuadfddError, match=r"min_throttle=0.5 \(highest while armed: 0.400\)"):
        select_segment(flight_frame(), min_throttle=0.5)


def test_upset_stays_in_the_segment_but_is_not_steady():
    frame = flight_frame(upset=(30.0, 35.0))
    segs = select_segment(frame)
    seg = segs.best
    assert seg.start == pytest.approx(12.0) and seg.stop == pytest.approx(49.9)
    assert seg.steady_seconds == pytest.approx(37.9 + 0.1 - 5.0, abs=1e-9)
    sel = segs.select(frame)
    upset = (sel["t"] >= 30.0) & (sel["t"] < 35.0)
    assert not sel.loc[upset, STEADY].any() and sel.loc[~upset, STEADY].all()


def test_land_detector_ends_the_flight():
    segs = select_segment(flight_frame(landed=lambda t: (t < 20.0) | (t >= 40.0)))
    assert segs.best.start == pytest.approx(22.0) and segs.best.stop == pytest.approx(39.9)


def test_two_flights_give_two_segments_and_best_is_the_longest():
    frame = flight_frame(landed=lambda t: (t >= 25.0) & (t < 30.0))
    segs = select_segment(frame)
    assert [(s.start, round(s.stop, 1)) for s in segs] == [(12.0, 24.9), (32.0, 49.9)]
    assert segs.best.start == 32.0
    assert segs.to_dict()["segments"][0]["duration_s"] == pytest.approx(12.9)


def test_unarmed_log_has_no_segment():
    frame = flight_frame()
    frame["armed"] = False
    with pytest.raises(QuadfddError, match="never armed"):
        select_segment(frame)
    assert select_segment(frame, armed=False).best.start == pytest.approx(12.0)


def test_short_flight_names_skip_start():
    with pytest.raises(QuadfddError, match=r"longest flight lasts 1.5 s, all of it inside skip_start=2 s"):
        select_segment(flight_frame(climb=(10.0, 11.5)))


def test_unsteady_flight_names_tilt_and_rate():
    frame = flight_frame(tilt_deg=40.0)
    with pytest.raises(QuadfddError) as err:
        select_segment(frame)
    msg = str(err.value)
    assert "0.0 s of steady flight" in msg and "max_tilt=30°" in msg and "largest 40°" in msg
    assert select_segment(frame, max_tilt=np.radians(45)).best.steady_seconds > 30


def test_min_duration_counts_steady_time():
    frame = flight_frame(upset=(14.0, 49.0))  # steady 12.0..13.9 and 49.0..49.9 s: 30 samples
    with pytest.raises(QuadfddError, match=r"holds 3.0 s of steady flight, less than min_duration=5 s"):
        select_segment(frame)
    assert select_segment(frame, min_duration=2.0).best.steady_seconds == pytest.approx(3.0)


@pytest.mark.parametrize("drop", ["armed", "battery_v", "phi"])
def test_missing_columns_are_named(drop):
    with pytest.raises(QuadfddError, match=drop):
        select_segment(flight_frame().drop(columns=drop))


def test_negative_threshold_is_refused():
    with pytest.raises(QuadfddError, match="skip_start must be a non-negative number"):
        select_segment(flight_frame(), skip_start=-1)


def test_select_refuses_another_frame():
    segs = select_segment(flight_frame())
    with pytest.raises(QuadfddError, match="same frame"):
        segs.select(flight_frame(duration=30.0))


# ----------------------------------------------------------------------------------- split_train
def test_split_train_uses_steady_rows_of_the_first_seconds_and_scores_the_rest():
    frame = flight_frame(upset=(13.0, 14.0))
    seg = select_segment(frame).select(frame)
    train, score = split_train(seg, 10.0)
    assert train["t"].min() == pytest.approx(12.0) and train["t"].max() == pytest.approx(21.9)
    assert len(train) == 100 - 10  # the upset second is not trained on
    assert score["t"].min() == pytest.approx(22.0) and len(train) + len(score) + 10 == len(seg)


def test_split_train_refuses_to_train_past_the_fault_onset():
    frame = flight_frame()
    frame[schema.FAULT_ONSET] = 20.0
    with pytest.raises(QuadfddError, match=r"past the fault onset at t = 20.00 s"):
        split_train(frame, 25.0)
    assert len(split_train(frame, 15.0).train) == 150


@pytest.mark.parametrize("seconds, pattern", [(0, "positive"), ("x", "positive"), (100.0, "nothing to score")])
def test_split_train_bad_seconds(seconds, pattern):
    with pytest.raises(QuadfddError, match=pattern):
        split_train(flight_frame(), seconds)


# ------------------------------------------------------------------------- on the shared logs
@pytest.fixture(scope="module")
def rflymad_frames():
    pytest.importorskip("pyulog")
    names = [n for n in shared_log_names() if n.startswith("rflymad")]
    if not names:
        pytest.skip("../shared/data/rflymad is absent")
    return [shared_log(n) for n in names]


def test_rflymad_segments_contain_the_fault_and_train_before_it(rflymad_frames):
    for log in rflymad_frames:
        segs = select_segment(log.frame)
        seg = segs.best
        onset = log.meta["fault_onset"]
        assert seg.start < onset < seg.stop, log.meta["source"]
        sel = segs.select(log.frame)
        # the motor-1 failure upsets the vehicle: the post-onset rows are scored, mostly not steady
        after = sel["t"] > onset + 0.5
        assert after.any() and sel.loc[after, STEADY].mean() < 0.5, log.meta["source"]
        train, score = split_train(sel, onset - seg.start - 1.0)
        assert train["t"].max() < onset <= score["t"].max()
