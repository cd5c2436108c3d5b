"""One vehicle per telemetry log: packets are split by MAVLink system id, non-autopilot components are
ignored, and a log of several vehicles is refused without --system (naming them).

The logs are written packet by packet with pymavlink's encoder (`logfile_writers.TlogWriter`): vehicle 1
flies the signals of `synthetic_logs`; vehicle 2 is another vehicle (8 V battery, other angles and PWM),
component 154 a gimbal sending its own ATTITUDE."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import synthetic_logs as syn
from logfile_writers import TlogWriter
from quadfdd.cli import main
from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError, UsageError
from quadfdd.logs.read import read_log

pytest.importorskip("pymavlink")

GIMBAL = 154


def _vehicle(w, mav, t, *, armed, volts, angle, pwm):
    ml = w.mavlink
    if round(t * 20) % 10 == 0:
        base = ml.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
        w.add(t, mav.heartbeat_encode(ml.MAV_TYPE_QUADROTOR, ml.MAV_AUTOPILOT_PX4, base, 0, 4), mav)
    if round(t * 20) % 4 == 0:
        w.add(t, mav.sys_status_encode(0, 0, 0, 500, int(round(volts * 1000)), -1, -1, 0, 0, 0, 0, 0, 0), mav)
    w.add(t, mav.servo_output_raw_encode(int(t * 1e6), 0, *[int(round(p)) for p in pwm], 0, 0, 0, 0), mav)
    w.add(t, mav.attitude_encode(int(round(t * 1000)), *angle, 0.01 * t, -0.02, 0.2), mav)


def write_two_vehicles(path, *, second="flying", gimbal=False):
    """Vehicle 1 as `synthetic_logs.write_tlog`; vehicle 2 `second` ("flying", "grounded": disarmed with
    idle motors, "heartbeat": only its disarmed HEARTBEAT, None); a gimbal on vehicle 1 with `gimbal`."""
    w = TlogWriter()
    one, two, cam = w.mav, w.sender(2), w.sender(1, GIMBAL)
    ml = w.mavlink
    for t in np.arange(int(syn.DURATION * 20) + 1) / 20.0:
        yaw = float(np.arctan2(np.sin(syn.psi_of(t)), np.cos(syn.psi_of(t))))
        _vehicle(w, one, t, armed=t >= syn.ARM_AT, volts=float(syn.battery_of(t)),
                 angle=(float(syn.phi_of(t)), float(syn.theta_of(t)), yaw), pwm=[syn.pwm_of(t, m) for m in range(1, 5)])
        if second in ("flying", "grounded"):
            _vehicle(w, two, t + 0.001, armed=second == "flying", volts=8.0, angle=(0.3, -0.2, 1.0),
                     pwm=[1000.0 if second == "grounded" else 1700.0] * 4)
        elif second == "heartbeat" and round(t * 20) % 10 == 0:
            w.add(t, two.heartbeat_encode(ml.MAV_TYPE_QUADROTOR, ml.MAV_AUTOPILOT_PX4, 0, 0, 3), two)
        if gimbal:
            if round(t * 20) % 10 == 0:
                w.add(t, cam.heartbeat_encode(ml.MAV_TYPE_GIMBAL, ml.MAV_AUTOPILOT_INVALID, 0, 0, 4), cam)
            w.add(t + 0.002, cam.attitude_encode(int(round(t * 1000)), 0.5, 0.4, -2.0, 1.0, 1.0, 1.0), cam)
    w.write(path)
    return path


def _is_vehicle_one(log):
    t = log.frame[schema.TIME].to_numpy()
    np.testing.assert_allclose(log.frame["theta"], syn.theta_of(t), atol=1e-6)
    np.testing.assert_allclose(log.frame["phi"], syn.phi_of(t), atol=1e-6)
    np.testing.assert_allclose(log.frame[schema.BATTERY_V], syn.battery_of(t), atol=2e-3)
    volts = (syn.pwm_of(t, 1) - 1000.0) / 1000.0 * syn.battery_of(t)
    np.testing.assert_allclose(log.frame["V1"], volts, atol=0.02)


def test_two_vehicles_are_refused_without_a_system_naming_both(tmp_path):
    path = write_two_vehicles(tmp_path / "two.tlog")
    with pytest.raises(QuadfddError, match=r"two.tlog holds 2 vehicles \(MAVLink systems 1, 2\).*--system N") as info:
        read_log(path)
    assert "ATTITUDE ×201" in str(info.value)


def test_each_system_reads_as_its_own_vehicle(tmp_path):
    path = write_two_vehicles(tmp_path / "two.tlog")
    one = read_log(path, system=1)
    _is_vehicle_one(one)
    assert one.meta["rate_hz"] == 20.0 and one.meta["format_info"]["system"] == 1
    two = read_log(path, system=2)
    np.testing.assert_allclose(two.frame[schema.BATTERY_V], 8.0)
    np.testing.assert_allclose(two.frame["theta"], -0.2, atol=1e-6)
    np.testing.assert_allclose(two.frame["V1"], 0.7 * 8.0, atol=1e-3)
    assert two.frame[schema.ARMED].all() and two.meta["rate_hz"] == 20.0
    with pytest.raises(UsageError, match="no vehicle with MAVLink system id 3"):
        read_log(path, system=3)


def test_a_grounded_second_vehicle_does_not_disarm_the_flying_one(tmp_path):
    for second in ("grounded", "heartbeat"):
        path = write_two_vehicles(tmp_path / f"{second}.tlog", second=second)
        log = read_log(path, system=1) if second == "grounded" else read_log(path)  # a heartbeat alone is no vehicle
        t = log.frame[schema.TIME].to_numpy()
        # vehicle 1 arms at ARM_AT; its heartbeats come every 0.5 s
        np.testing.assert_array_equal(log.frame[schema.ARMED].to_numpy(), t >= syn.ARM_AT)
        _is_vehicle_one(log)


def test_a_gimbal_attitude_is_not_the_vehicle_attitude(tmp_path):
    path = write_two_vehicles(tmp_path / "gimbal.tlog", second=None, gimbal=True)
    log = read_log(path)
    _is_vehicle_one(log)
    assert log.meta["rate_hz"] == 20.0
    assert any(f"1/{GIMBAL}: 222" in n for n in log.meta["notes"])  # 201 ATTITUDE + 21 HEARTBEAT ignored


def test_logs_info_lists_the_systems_and_export_needs_one(tmp_path):
    path = write_two_vehicles(tmp_path / "two.tlog")
    out = CliRunner().invoke(main, ["logs-info", str(path)])
    assert out.exit_code == 0, out.output
    assert "several vehicles: system 1 (ATTITUDE ×201" in out.output and "system 2 (ATTITUDE ×201" in out.output
    report = json.loads(CliRunner().invoke(main, ["logs-info", "--json", str(path)]).output)["logs"][0]
    assert sorted(report["systems"]) == ["1", "2"]
    out = CliRunner().invoke(main, ["logs-info", "--system", "2", str(path)])
    assert out.exit_code == 0 and "MAVLink system 2 read" in out.output
    csv = tmp_path / "two.csv"
    out = CliRunner().invoke(main, ["export", str(path), "--out", str(csv)])
    assert out.exit_code == 1 and "holds 2 vehicles" in out.output and not csv.exists()
    out = CliRunner().invoke(main, ["export", str(path), "--system", "1", "--out", str(csv)])
    assert out.exit_code == 0, out.output
    import pandas as pd

    battery = pd.read_csv(csv)[schema.BATTERY_V].to_numpy()
    assert battery.min() > 15.0  # vehicle 1 only: no row of vehicle 2's 8 V
