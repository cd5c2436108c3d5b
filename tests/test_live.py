"""The live path's stacked linear map (issue 16) against the secondary-variable transform it replaces."""

from __future__ import annotations

import numpy as np
import pytest

import flight_sim as fs
from quadfdd import schema

pytest.importorskip("pyulog")

from quadfdd.diagnosis.flight import FlightFDD  # noqa: E402
from quadfdd.diagnosis.live import LinearStages, LiveMonitor  # noqa: E402
from quadfdd.io.logs import read_log  # noqa: E402


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    d = tmp_path_factory.mktemp("live")
    model = FlightFDD().fit([read_log(fs.write_hover_ulog(d / "healthy.ulg", 2))])
    faulty = read_log(fs.write_hover_ulog(d / "faulty.ulg", 1, fault_at=30.0), rate_hz=model.rate_hz_)
    return model, faulty.frame.to_dict("records")


def _events(mon):
    return sorted((e.t, e.kind, e.stage, e.message) for e in mon.events)


def test_stacked_map_gives_each_stages_score_one(flight):
    model, records = flight
    mon = LiveMonitor(model)
    rng = np.random.default_rng(3)
    for rec in rng.choice(records, 20):
        keys, values = mon._values(rec)
        linear = mon._linear_map(keys)
        assert linear is not None  # angles, rates, voltages and gyro products only: the map exists
        t2, spe = linear.statistics(LinearStages.monomials(values, [keys.index(r) for r in schema.RATES]))
        xs = mon._stage_inputs(dict(zip(keys, values)))
        ref = np.array([model.fdd_.monitors_[s].score_one(x) for s, x in zip(mon.stages, xs)])
        np.testing.assert_allclose(np.c_[t2, spe], ref, rtol=1e-9, atol=1e-12)


def test_live_events_equal_the_transform_path_and_the_threaded_verdicts(flight):
    model, records = flight
    fast, slow, threaded = LiveMonitor(model), LiveMonitor(model), LiveMonitor(model, background=True)
    slow._linear_map = lambda keys: None  # forces the per-sample transform
    for rec in records:
        fast.update(rec)
        slow.update(rec)
        threaded.update(rec)
    threaded.close()
    assert any(e.kind == "verdict" for e in fast.events)
    assert _events(fast) == _events(slow) == _events(threaded)
    assert fast.n_scored == slow.n_scored == threaded.n_scored


def test_a_stage_that_is_not_affine_in_the_sample_keeps_the_transform():
    calls = []

    def squared(row):
        calls.append(row)
        return [np.array([row["a"] ** 2, row["psi_dot"]])]

    class Mon:  # the monitor is never reached: the probe fails first
        pass

    assert LinearStages.build(["a", *schema.RATES], squared, [Mon()]) is None
    assert calls
