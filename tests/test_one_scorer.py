"""One causal scorer on every shared flight log: the log scored at once (`quadfdd log`), fed
sample by sample to `LiveMonitor`, and replayed as a MAVLink stream into `quadfdd live`, give the same
verdict, components and alarm episodes. Skipped when ../shared/data is absent."""

from __future__ import annotations

import json

import pytest

from shared_data import DATA

pytest.importorskip("pyulog")
pytest.importorskip("pymavlink")

CUT = DATA / "ardupilot_cutprop"
RFLY = DATA / "rflymad"
HOVER = ["hover_good_prop_1.BIN", "hover_good_prop_2.BIN", "hover_10mm_cut_1.BIN", "hover_25mm_cut_1.BIN"]
STRAIGHT = ["straight_good_prop_1.BIN", "straight_good_prop_2.BIN", "straight_25mm_cut_1.BIN"]
RFLY_KINDS = {"SITL": ["TestCase_1_1000000000.ulg", "TestCase_3_1000000002.ulg", "TestCase_5_1000000004.ulg"],
              "HIL": ["TestCase_1_2000000000.ulg", "TestCase_3_2000000002.ulg", "TestCase_5_2000000004.ulg"]}


def _cases():
    """(log path, training logs as (path, before_onset)) for every shared flight log."""
    out = []
    if CUT.is_dir():
        out += [(CUT / n, [(CUT / HOVER[0], False)]) for n in HOVER]
        out += [(CUT / n, [(CUT / STRAIGHT[0], False)]) for n in STRAIGHT if (CUT / n).is_file()]
    if RFLY.is_dir():
        for names in RFLY_KINDS.values():
            for n in names:
                out.append((RFLY / n, [(RFLY / o, True) for o in names if o != n]))
    return [c for c in out if c[0].is_file() and all(p.is_file() for p, _ in c[1])]


CASES = _cases()
_MODELS: dict = {}


def _model(training):
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    key = tuple(str(p) for p, _ in training)
    if key not in _MODELS:
        rate = read_log(training[0][0]).meta["rate_hz"]
        logs = [read_log(p, rate_hz=rate) for p, _ in training]
        _MODELS[key] = FlightFDD().fit([log.before_onset(1.0) if pre else log for log, (_, pre) in zip(logs, training)])
    return _MODELS[key]


def _episodes(items):
    return [(e["rule"], e["start_s"], e["confirmed_s"], e["stop_s"]) for e in items]


@pytest.mark.skipif(not CASES, reason="../shared/data is absent")
@pytest.mark.parametrize("case", CASES, ids=[c[0].name for c in CASES])
def test_a_log_fed_sample_by_sample_is_scored_as_the_log(case):
    from quadfdd.flight.live import LiveMonitor
    from quadfdd.logs.read import read_log

    path, training = case
    model = _model(training)
    log = read_log(path, rate_hz=model.rate_hz_)
    offline = model.diagnose(log)
    mon = LiveMonitor(model, background=True)
    for rec in log.frame.to_dict("records"):
        mon.update(rec)
    live = mon.summary()
    assert (live["status"], live["components"]) == (offline.status, offline.components)
    assert _episodes(live["episodes"]) == _episodes(offline.episodes)
    assert live["counts"] == offline.counts


REPLAYED = [c for c in CASES if c[0].name in ("hover_good_prop_2.BIN", "hover_25mm_cut_1.BIN",
                                             "TestCase_3_2000000002.ulg")]


@pytest.mark.skipif(not REPLAYED, reason="../shared/data is absent")
@pytest.mark.parametrize("case", REPLAYED, ids=[c[0].name for c in REPLAYED])
def test_replay_into_live_gives_the_offline_verdict(case, tmp_path):
    """`quadfdd replay LOG stream.tlog --rate R` then `quadfdd live stream.tlog --json`: the flight as MAVLink
    packets on the model's time base, through the real parser, vehicle filter and sample assembler: the
    verdict and motors of `quadfdd log`, and every alarm episode within one sample of the offline one."""
    from click.testing import CliRunner

    from live_replay import replay_into_live
    from quadfdd.cli import main

    path, training = case
    model = _model(training)
    model_path = tmp_path / "m.zip"
    model.save(model_path)
    out = CliRunner().invoke(main, ["log", str(path), "--model", str(model_path), "--json"])
    assert out.exit_code == 0, out.output
    offline = json.loads(out.stdout)["logs"][0]
    # sent on the time base `quadfdd log --model` reads the log on (the model's rate)
    objects = replay_into_live(path, model_path, tmp_path, replay_args=("--rate", model.rate_hz_))
    live = objects[-1]
    assert live["kind"] == "summary"
    assert (live["status"], live["components"]) == (offline["status"], offline["components"])
    dt = 1.0 / model.rate_hz_
    a, b = _episodes(live["episodes"]), _episodes(offline["episodes"])
    assert [e[0] for e in a] == [e[0] for e in b]
    for x, y in zip(a, b):
        # one sample, and the 1 ms resolution of MAVLink's time_boot_ms
        assert abs(x[1] - y[1]) <= dt + 1e-3 and abs(x[2] - y[2]) <= dt + 1e-3, (x, y)


DISTURBED = [c for c in CASES if c[0].name in ("hover_good_prop_2.BIN", "hover_25mm_cut_1.BIN")]


@pytest.mark.skipif(not DISTURBED, reason="../shared/data is absent")
@pytest.mark.parametrize("case", DISTURBED, ids=[c[0].name for c in DISTURBED])
def test_a_jittered_lossy_stream_with_duplicates_keeps_the_offline_verdict(case):
    """The log's samples as a rough link delivers them: time stamps jittered by up to ±20 % of a period,
    5 % of the samples lost, a burst of 30 duplicates: the verdict and the motors of the log scored at
    once; the duplicates are counted, not scored."""
    import numpy as np

    from quadfdd.flight.live import LiveMonitor
    from quadfdd.logs.read import read_log

    path, training = case
    model = _model(training)
    log = read_log(path, rate_hz=model.rate_hz_)
    offline = model.diagnose(log)
    rng = np.random.default_rng(7)
    recs = log.frame.to_dict("records")
    dt = 1.0 / model.rate_hz_
    for r in recs:
        r["t"] += rng.uniform(-0.2, 0.2) * dt
    kept = [r for r in recs if rng.random() >= 0.05]
    burst = len(kept) // 2
    stream = kept[:burst] + [kept[burst - 1]] * 30 + kept[burst:]
    mon = LiveMonitor(model, background=True)
    for rec in stream:
        mon.update(rec)
    live = mon.summary()
    assert mon.n_out_of_order >= 30
    assert (live["status"], live["components"]) == (offline.status, offline.components)
