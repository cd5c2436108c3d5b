"""Older and leaner logs read (ArduCopter 3.4's CURR and NKF1, attitude from XKF1 or AHR2 without ATT,
a ULog topic logged only as another instance), `logs-info` describes a log it cannot analyse, and the
campaign's misleading reader messages say what is wrong (reversed ULog stamps)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import logfile_writers
import synthetic_logs as syn
from quadfdd.cli import main
from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.logs.read import read_log

pytest.importorskip("pyulog")
pytest.importorskip("pymavlink")


@pytest.mark.parametrize("attitude", ["NKF1", "XKF1", "AHR2"])
def test_arducopter_3_4_and_lean_logs_read_attitude_and_battery_from_what_they_have(tmp_path, attitude):
    log = read_log(syn.write_dataflash(tmp_path / "old.BIN", attitude=attitude, battery="CURR"))
    f, t = log.frame, log.frame[schema.TIME].to_numpy()
    assert log.meta["topics_used"]["attitude"] == attitude and log.meta["topics_used"]["battery"] == "CURR"
    centi = np.radians(0.005) + 1e-9  # the angles are logged in centidegrees
    np.testing.assert_allclose(f["theta"], syn.theta_of(t), atol=centi)
    np.testing.assert_allclose(f["phi"], syn.phi_of(t), atol=centi)
    np.testing.assert_allclose(np.unwrap(f["psi"]) % (2 * np.pi), np.radians(syn.yaw_deg_of(t)) % (2 * np.pi),
                               atol=centi)
    np.testing.assert_allclose(f[schema.BATTERY_V], syn.battery_of(t), atol=0.006)  # centivolts
    assert any(n.startswith(f"attitude from {attitude}") for n in log.meta["notes"])
    assert not any(c in f for c in schema.REFS)  # no setpoints without ATT


def test_logs_info_describes_a_log_it_cannot_analyse(tmp_path):
    path = syn.write_ulog(tmp_path / "nobat.ulg", battery=False)
    out = CliRunner().invoke(main, ["logs-info", str(path)])
    assert out.exit_code == 0, out.output
    assert "missing: battery voltage (needs battery_status)" in out.output
    assert "read: attitude=vehicle_attitude, rates=vehicle_angular_velocity, motors=actuator_outputs" in out.output
    assert "not analysable: nobat.ulg: this ulog log has no battery voltage" in out.output
    report = json.loads(CliRunner().invoke(main, ["logs-info", "--json", str(path)]).output)["logs"][0]
    assert report["missing"] == {"battery": "battery_status"} and report["meta"] is None
    out = CliRunner().invoke(main, ["logs-info", "--battery-voltage", "15", str(path)])
    assert "battery voltage assumed constant at 15 V" in out.output


def test_a_ulog_topic_logged_only_as_another_instance_is_read_with_a_note(tmp_path):
    log = read_log(syn.write_ulog(tmp_path / "multi.ulg", attitude_instance=200))
    t = log.frame[schema.TIME].to_numpy()
    np.testing.assert_allclose(log.frame["theta"], syn.theta_of(t), atol=2e-6)
    assert "vehicle_attitude: instance 200 read (instance 0 is not logged)" in log.meta["notes"]


def test_reversed_ulog_stamps_are_named_not_called_a_missing_overlap(tmp_path, monkeypatch):
    original = logfile_writers.ULogWriter.to_bytes

    def backwards(self):  # the data section written latest first: every topic's stamps run backwards
        self.data = [(-ts, chunk) for ts, chunk in self.data]
        return original(self)

    monkeypatch.setattr(logfile_writers.ULogWriter, "to_bytes", backwards)
    path = syn.write_ulog(tmp_path / "reversed.ulg", labels=False)
    with pytest.raises(QuadfddError, match=r"vehicle_attitude: 500 of 501 samples go back in time \(their stamps are "
                                           r"out of order, most of them: the stamps run backwards\) and were dropped"):
        read_log(path)
