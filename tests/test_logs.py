"""Flight-log readers: numbers written into small logs come back; bad input gives one clear message;
the shared real logs (../shared/data, when present) read, with labels matching the raw topics."""

from __future__ import annotations

import json
import os
import re
import struct

import numpy as np
import pytest

import synthetic_logs as syn
from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.logs.read import read_log
from quadfdd.vehicle.airframe import quad_plus
from quadfdd.vehicle.motor import MotorLag
from shared_data import DATA, shared_log, shared_log_names

pytest.importorskip("pyulog")
pytest.importorskip("pymavlink")

RPM = 2 * np.pi / 60


def expected_volts(t, motor):
    return (syn.pwm_of(t, motor) - 1000.0) / 1000.0 * syn.battery_of(t)


# ------------------------------------------------------------------------------------ PX4 ULog
@pytest.fixture(scope="module")
def ulog_path(tmp_path_factory):
    return syn.write_ulog(tmp_path_factory.mktemp("ulog") / "synthetic.ulg")


@pytest.fixture(scope="module")
def ulog(ulog_path):
    return read_log(ulog_path)


def test_ulog_time_base_is_uniform_at_the_attitude_rate(ulog):
    t = ulog.frame[schema.TIME].to_numpy()
    assert ulog.meta["rate_hz"] == 50.0
    np.testing.assert_allclose(np.diff(t), 0.02, atol=1e-9)
    assert t[0] == pytest.approx(0.0) and t[-1] == pytest.approx(syn.DURATION)
    assert ulog.meta["duration_s"] == pytest.approx(syn.DURATION)


def test_ulog_angles_come_back_from_the_quaternion(ulog):
    f, t = ulog.frame, ulog.frame[schema.TIME].to_numpy()
    # yaw 3.0 + 0.2 t passes +pi: the quaternion's yaw wraps, the frame's must stay continuous
    np.testing.assert_allclose(f["psi"], syn.psi_of(t), atol=2e-6)
    np.testing.assert_allclose(f["theta"], syn.theta_of(t), atol=2e-6)
    np.testing.assert_allclose(f["phi"], syn.phi_of(t), atol=2e-6)


def test_ulog_body_rates_are_p_q_r_and_no_euler_rates_are_made_up(ulog):
    f, t = ulog.frame, ulog.frame[schema.TIME].to_numpy()
    p, q, r = syn.rates_of(t)
    np.testing.assert_allclose(f["p"], p, atol=1e-6)
    np.testing.assert_allclose(f["q"], q, atol=1e-6)
    np.testing.assert_allclose(f["r"], r, atol=1e-6)
    assert not set(schema.EULER_RATES) & set(f.columns) and "rates_are" not in ulog.meta


def test_ulog_voltage_is_normalised_pwm_times_battery(ulog):
    f, t = ulog.frame, ulog.frame[schema.TIME].to_numpy()
    np.testing.assert_allclose(f["battery_v"], syn.battery_of(t), atol=1e-5)
    for m in range(1, 5):
        np.testing.assert_allclose(f[f"V{m}"], expected_volts(t, m), atol=1e-4)
    assert ulog.meta["topics_used"]["motors"] == "actuator_outputs"


def test_ulog_actuator_motors_are_preferred_and_read_as_normalised(tmp_path):
    log = read_log(syn.write_ulog(tmp_path / "m.ulg", motors="actuator_motors"))
    t = log.frame[schema.TIME].to_numpy()
    assert log.meta["topics_used"]["motors"] == "actuator_motors"
    for m in range(1, 5):
        np.testing.assert_allclose(log.frame[f"V{m}"], expected_volts(t, m), atol=1e-4)


def test_ulog_rotor_speeds_are_estimated_and_flagged_without_esc(ulog):
    assert ulog.meta["estimated"] == ["Omega1", "Omega2", "Omega3", "Omega4"]
    assert not ulog.meta["esc_rpm"]
    f, t = ulog.frame, ulog.frame[schema.TIME].to_numpy()
    model, dt = MotorLag(), 0.02
    # a first-order lag sampled with zero-order hold follows a ramp input late by
    # L = dt / (1 - exp(-dt / tau)) (its steady-state ramp error), once the start-up transient is gone
    lag = dt / (1 - np.exp(-dt / model.tau))
    late = t > 1.0
    for m in range(1, 5):
        np.testing.assert_allclose(f[f"Omega{m}"][late], model.k_omega * expected_volts(t[late] - lag, m),
                                   rtol=1e-4)


def test_ulog_esc_rpm_is_measured_rotor_speed(tmp_path):
    log = read_log(syn.write_ulog(tmp_path / "esc.ulg", esc=True))
    t = log.frame[schema.TIME].to_numpy()
    assert log.meta["esc_rpm"] and log.meta["estimated"] == []
    for m in range(1, 5):
        np.testing.assert_allclose(log.frame[f"Omega{m}"], syn.rpm_of(t, m) * RPM, rtol=1e-6)


def test_ulog_states_take_the_previous_value(ulog):
    f, t = ulog.frame, ulog.frame[schema.TIME].to_numpy()
    np.testing.assert_array_equal(f["armed"], t >= syn.ARM_AT - 1e-9)
    np.testing.assert_array_equal(f["landed"], t < syn.TAKEOFF_AT - 1e-9)
    assert ulog.meta["armed_source"] == "actuator_armed"


def test_armed_is_inferred_from_the_commands_without_an_arming_record(tmp_path):
    log = read_log(syn.write_ulog(tmp_path / "noarm.ulg", arming_topic=False))
    assert log.meta["armed_source"].startswith("inferred")
    assert log.frame["armed"].all()  # every command is above 0.25 in this log
    assert any("no arming record" in note for note in log.meta["notes"])


def test_streams_that_never_overlap(ulog_path):
    from quadfdd.logs.read import build_flight_log
    from quadfdd.logs.ulog import read_ulog

    raw = read_ulog(ulog_path, n_motors=4)
    raw.streams["motors"].t = raw.streams["motors"].t + 100.0  # motors logged after everything else
    with pytest.raises(QuadfddError, match="do not overlap in time"):
        build_flight_log(raw)


def test_ulog_rflymad_labels(ulog):
    f, t = ulog.frame, ulog.frame[schema.TIME].to_numpy()
    after = t >= syn.FAULT_AT - 1e-9
    assert set(f.loc[~after, "fault"]) == {"healthy"}
    assert set(f.loc[after, "fault"]) == {"motor_loe"}
    assert set(f.loc[after, "fault_components"]) == {"1"}
    np.testing.assert_allclose(f.loc[after, "fault_severity"], 1 - syn.EFFICIENCY[0], atol=1e-6)
    np.testing.assert_allclose(f["fault_onset"], syn.FAULT_AT)
    assert ulog.meta["fault_onset"] == pytest.approx(syn.FAULT_AT)
    np.testing.assert_allclose(ulog.meta["fault"]["efficiency"], syn.EFFICIENCY, atol=1e-6)


def test_one_damaged_label_sample_moves_neither_the_onset_nor_the_motor(tmp_path):
    """A ULog has no checksum: one label sample's mode byte turned to 41 or to 1 before the injection, a 0
    after it, or one motor-1 efficiency damaged, and the onset, the motor and its efficiency stay."""
    k_onset = int(round(syn.FAULT_AT * 10))
    damage = {20: (41, None), 30: (1, None), k_onset + 5: (0, None), k_onset + 8: (1, 1e30)}
    log = read_log(syn.write_ulog(tmp_path / "damaged.ulg", label_damage=damage))
    assert log.meta["fault_onset"] == pytest.approx(syn.FAULT_AT)
    np.testing.assert_allclose(log.meta["fault"]["efficiency"], syn.EFFICIENCY, atol=1e-6)
    assert log.meta["fault"]["components"] == "1"
    assert any("3 of" in n and "label samples set aside as damaged" in n for n in log.meta["notes"])
    t = log.frame[schema.TIME].to_numpy()
    assert set(log.frame.loc[t < syn.FAULT_AT - 1e-9, "fault"]) == {"healthy"}


def test_ulog_meta_is_json_and_names_the_airframe(ulog):
    text = json.dumps(ulog.meta)
    assert json.loads(text)["airframe"] == "quad-x"
    assert ulog.airframe.n_motors == 4 and ulog.meta["format"] == "ulog"
    assert "vehicle_attitude" in ulog.meta["topics_present"]


def test_labelled_but_healthy_log(tmp_path):
    log = read_log(syn.write_ulog(tmp_path / "healthy.ulg", fault=False))
    assert set(log.frame["fault"]) == {"healthy"} and log.frame["fault_onset"].isna().all()
    assert log.meta["fault_onset"] is None and log.meta["fault"]["label"] is None
    assert "healthy throughout" in log.summary()


def test_flight_log_pickles_for_worker_processes(ulog):
    import pickle

    back = pickle.loads(pickle.dumps(ulog))
    assert back.meta == ulog.meta and back.airframe == ulog.airframe
    assert back.frame.equals(ulog.frame)


def test_plot_shares_one_time_axis(ulog):
    import matplotlib

    matplotlib.use("Agg")
    fig = ulog.plot()
    axes = fig.get_axes()
    assert len(axes) == 4
    assert all(ax.get_shared_x_axes().joined(axes[0], ax) for ax in axes[1:])
    named = [line.get_label() for line in axes[2].get_lines() if not line.get_label().startswith("_")]
    assert named == ["V1", "V2", "V3", "V4"]
    assert any(line.get_xdata()[0] == syn.FAULT_AT for line in axes[2].get_lines())  # onset marked
    matplotlib.pyplot.close(fig)


def test_rate_and_airframe_are_configurable(ulog_path):
    log = read_log(ulog_path, rate_hz=20, airframe=quad_plus())
    t = log.frame[schema.TIME].to_numpy()
    np.testing.assert_allclose(np.diff(t), 0.05, atol=1e-9)
    np.testing.assert_allclose(log.frame["phi"], syn.phi_of(t), atol=2e-6)
    assert log.meta["airframe"] == "quad-plus"
    assert read_log(ulog_path, airframe="quad-plus").airframe == quad_plus()


def test_pwm_range_is_configurable(tmp_path):
    log = read_log(syn.write_ulog(tmp_path / "p.ulg"), pwm_range=(1100, 1900))
    t = log.frame[schema.TIME].to_numpy()
    u = np.clip((syn.pwm_of(t, 2) - 1100) / 800, 0, 1)
    np.testing.assert_allclose(log.frame["V2"], u * syn.battery_of(t), atol=1e-4)


def test_missing_battery_needs_an_assumed_voltage(tmp_path):
    path = syn.write_ulog(tmp_path / "nobat.ulg", battery=False)
    # the command line's option beside the library's parameter (the line reaches both)
    with pytest.raises(QuadfddError, match=r"battery_status.*--battery-voltage \(battery_voltage=\)"):
        read_log(path)
    log = read_log(path, battery_voltage=15.0)
    assert "battery_v" in log.meta["estimated"]
    t = log.frame[schema.TIME].to_numpy()
    np.testing.assert_allclose(log.frame["V1"], (syn.pwm_of(t, 1) - 1000) / 1000 * 15.0, atol=1e-4)


# ------------------------------------------------------------------------------- bad ULog input
def test_missing_attitude_topic_is_named_with_the_topics_present(tmp_path):
    with pytest.raises(QuadfddError) as err:
        read_log(syn.write_ulog(tmp_path / "noatt.ulg", attitude=False))
    msg = str(err.value)
    assert "vehicle_attitude" in msg and "battery_status" in msg and "noatt.ulg" in msg


def test_no_motor_outputs(tmp_path):
    with pytest.raises(QuadfddError, match=r"no motor outputs \(needs actuator_motors or actuator_outputs\)"):
        read_log(syn.write_ulog(tmp_path / "nomot.ulg", motors=None))


def test_fewer_outputs_than_motors(tmp_path):
    path = syn.write_ulog(tmp_path / "few.ulg", n_outputs=4)
    with pytest.raises(QuadfddError, match=r"no output\[4\].*5 motors"):
        read_log(path, airframe=_five_motor_airframe())


def _five_motor_airframe():
    from quadfdd.vehicle.airframe import Airframe

    angles = np.linspace(0, 2 * np.pi, 5, endpoint=False)
    return Airframe.from_positions("penta", np.c_[np.cos(angles), np.sin(angles)] * 0.2,
                                   (1, -1, 1, -1, 1), (0.03, 0.03, 0.05))


def test_truncated_ulog_without_data(tmp_path, ulog_path):
    raw = ulog_path.read_bytes()
    cut = raw.index(b"vehicle_attitude", raw.index(b"A"))  # ends inside the subscriptions
    path = tmp_path / "cut.ulg"
    path.write_bytes(raw[:cut])
    with pytest.raises(QuadfddError, match="truncated"):
        read_log(path)


def test_ulog_cut_mid_data_reads_what_is_there(tmp_path, ulog_path):
    raw = ulog_path.read_bytes()
    path = tmp_path / "half.ulg"
    path.write_bytes(raw[: len(raw) * 3 // 5])
    log = read_log(path)
    assert 0 < log.meta["duration_s"] < syn.DURATION


@pytest.mark.parametrize("name, content, pattern", [
    ("random.ulg", os.urandom(4096), "is not a valid PX4 ULog"),
    ("random.bin", os.urandom(4096), "is not a valid ArduPilot DataFlash log"),
    ("random.dat", os.urandom(4096), "not a recognised flight log"),
    ("empty.ulg", b"", "is empty"),
])
def test_not_a_log(tmp_path, name, content, pattern):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(QuadfddError, match=pattern):
        read_log(path)


def test_ulog_header_followed_by_garbage(tmp_path, ulog_path):
    path = tmp_path / "garbage.ulg"
    path.write_bytes(ulog_path.read_bytes()[:16] + np.random.default_rng(1).bytes(20000))
    with pytest.raises(QuadfddError, match="garbage.ulg"):
        read_log(path)


def test_missing_file():
    with pytest.raises(QuadfddError, match="not found"):
        read_log("no/such/flight.ulg")


@pytest.mark.parametrize("kwargs, pattern", [
    ({"rate_hz": 0}, "rate_hz must be a positive number"),
    ({"pwm_range": (2000, 1000)}, "pwm_range must satisfy min < max"),
    ({"airframe": "hexa-y"}, "unknown airframe"),
    ({"motor_model": None, "rate_hz": "fast"}, "rate_hz"),
])
def test_bad_arguments(ulog_path, kwargs, pattern):
    with pytest.raises(QuadfddError, match=pattern):
        read_log(ulog_path, **kwargs)


# -------------------------------------------------------------------------- ArduPilot DataFlash
@pytest.fixture(scope="module")
def dataflash(tmp_path_factory):
    return read_log(syn.write_dataflash(tmp_path_factory.mktemp("df") / "synthetic.BIN"))


def test_dataflash_angles_and_rates_in_radians(dataflash):
    f, t = dataflash.frame, dataflash.frame[schema.TIME].to_numpy()
    assert dataflash.meta["format"] == "dataflash" and dataflash.meta["rate_hz"] == 10.0
    np.testing.assert_allclose(f["theta"], syn.theta_of(t), atol=1e-6)
    np.testing.assert_allclose(f["phi"], syn.phi_of(t), atol=1e-6)
    # 350° + 4°/s passes 360°: read as -10° + 4°/s, continuous
    np.testing.assert_allclose(f["psi"], np.radians(-10.0 + 4.0 * t), atol=1e-6)
    p, q, r = syn.rates_of(t)
    np.testing.assert_allclose(f[["p", "q", "r"]].to_numpy(), np.c_[p, q, r], atol=1e-6)


def test_dataflash_motors_follow_servo_functions_and_rc3_range(dataflash):
    f, t = dataflash.frame, dataflash.frame[schema.TIME].to_numpy()
    assert dataflash.meta["format_info"]["pwm_range"] == [syn.RC3_MIN, syn.RC3_MAX]
    for m in range(1, 5):
        u = np.clip((syn.pwm_of(t, m) - syn.RC3_MIN) / (syn.RC3_MAX - syn.RC3_MIN), 0, 1)
        np.testing.assert_allclose(f[f"V{m}"], u * syn.battery_of(t), atol=1e-5)


def test_dataflash_events_give_armed_and_landed(dataflash):
    f, t = dataflash.frame, dataflash.frame[schema.TIME].to_numpy()
    np.testing.assert_array_equal(f["armed"], t >= syn.ARM_AT - 1e-9)
    np.testing.assert_array_equal(f["landed"], t < syn.TAKEOFF_AT - 1e-9)


def test_dataflash_without_rcou_names_it(tmp_path):
    with pytest.raises(QuadfddError) as err:
        read_log(syn.write_dataflash(tmp_path / "normotors.BIN", rcou=False))
    msg = str(err.value)
    assert "no motor outputs (needs RCOU)" in msg and "ATT" in msg and "BAT" in msg


def test_dataflash_magic_then_garbage(tmp_path):
    path = tmp_path / "garbage.bin"
    path.write_bytes(b"\xa3\x95\x80" + np.random.default_rng(2).bytes(20000))
    with pytest.raises(QuadfddError, match="garbage.bin"):
        read_log(path)


def test_dataflash_truncated_mid_message_still_reads(tmp_path):
    raw = syn.write_dataflash(tmp_path / "full.BIN").read_bytes()
    path = tmp_path / "cut.BIN"
    path.write_bytes(raw[: len(raw) // 2 + 7])
    log = read_log(path)
    assert 0 < log.meta["duration_s"] < syn.DURATION


# ---------------------------------------------------------------------------- MAVLink telemetry
def test_tlog_reads_like_the_stream(tmp_path):
    log = read_log(syn.write_tlog(tmp_path / "flight.tlog"))
    f, t = log.frame, log.frame[schema.TIME].to_numpy()
    assert log.meta["format"] == "tlog" and log.meta["rate_hz"] == 20.0
    np.testing.assert_allclose(f["psi"], syn.psi_of(t), atol=1e-5)
    np.testing.assert_allclose(f["phi"], syn.phi_of(t), atol=1e-6)
    for m in range(1, 5):
        np.testing.assert_allclose(f[f"V{m}"], expected_volts(t, m), atol=2e-3)
    np.testing.assert_array_equal(f["armed"], t >= syn.ARM_AT - 1e-6)


def test_tlog_attitude_target_gives_the_setpoints(tmp_path):
    log = read_log(syn.write_tlog(tmp_path / "target.tlog", setpoint=True))
    f, t = log.frame, log.frame[schema.TIME].to_numpy()
    assert log.meta["topics_used"]["setpoint"] == "ATTITUDE_TARGET"
    psi_ref, theta_ref, phi_ref = syn.setpoint_of(t)
    np.testing.assert_allclose(f["psi_ref"], psi_ref, atol=1e-5)  # continuous through +pi, like psi
    np.testing.assert_allclose(f["theta_ref"], theta_ref, atol=1e-6)
    np.testing.assert_allclose(f["phi_ref"], phi_ref, atol=1e-6)


def test_every_role_the_decoder_returns_has_a_tlog_source():
    from pymavlink.dialects.v20 import ardupilotmega as ml

    from quadfdd.logs import tlog
    from quadfdd.mavlink.roles import decode

    mav = ml.MAVLink(None, srcSystem=1, srcComponent=1)
    messages = [mav.attitude_encode(0, 0.1, 0.2, 0.3, 0, 0, 0),
                mav.servo_output_raw_encode(0, 0, *[1500] * 8),
                mav.sys_status_encode(0, 0, 0, 0, 12000, -1, -1, 0, 0, 0, 0, 0, 0),
                mav.battery_status_encode(0, 0, 0, 0, [4000] * 3 + [65535] * 7, -1, -1, -1, -1),
                mav.heartbeat_encode(ml.MAV_TYPE_QUADROTOR, ml.MAV_AUTOPILOT_PX4, 0, 0, 4),
                mav.extended_sys_state_encode(0, ml.MAV_LANDED_STATE_IN_AIR),
                mav.esc_telemetry_1_to_4_encode([0] * 4, [0] * 4, [0] * 4, [0] * 4, [1000] * 4, [0] * 4),
                mav.attitude_target_encode(0, 0, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5)]
    assert sorted({m.get_type() for m in messages}) == sorted(tlog.MESSAGES)
    roles = {role for m in messages for role in decode(m)}
    assert roles == set(tlog._SOURCES)


# ------------------------------------------------------------------------- damaged time stamps
def restamp(raw: bytes, old: bytes, new: bytes, count: int = -1) -> bytes:
    """`raw` with (the first `count`) packed time stamps `old` replaced by `new`; asserts they are there."""
    assert old in raw
    return raw.replace(old, new, count)


def test_dataflash_one_huge_timeus_does_not_grow_the_grid(tmp_path):
    raw = syn.write_dataflash(tmp_path / "full.BIN").read_bytes()
    us = struct.pack("<Q", 40_000_000 + 5_000_000)  # ATT, RATE and RCOU at t = 5 s
    path = tmp_path / "spike.BIN"
    path.write_bytes(restamp(raw, us, struct.pack("<Q", 10**14)))
    log = read_log(path)
    assert log.meta["rate_hz"] == 10.0 and log.meta["duration_s"] == pytest.approx(syn.DURATION)
    t = log.frame[schema.TIME].to_numpy()
    kept = np.delete(np.arange(101) / 10.0, 50)  # the 10 Hz samples without t = 5 s
    np.testing.assert_allclose(log.frame["theta"], np.interp(t, kept, syn.theta_of(kept)), atol=1e-6)
    assert {"ATT: 1 sample(s) with a damaged time stamp (far from both neighbours, or not finite) dropped",
            "RCOU: 1 sample(s) with a damaged time stamp (far from both neighbours, or not finite) dropped"} \
        <= set(log.meta["notes"])


def test_dataflash_damaged_first_stamp_moves_the_origin_to_the_data(tmp_path):
    raw = syn.write_dataflash(tmp_path / "full.BIN").read_bytes()
    path = tmp_path / "origin.BIN"
    path.write_bytes(restamp(raw, struct.pack("<Q", 40_000_000), struct.pack("<Q", 10**14), count=1))
    log = read_log(path)
    t = log.frame[schema.TIME].to_numpy()
    assert t[0] == pytest.approx(0.0) and log.meta["duration_s"] == pytest.approx(syn.DURATION)
    np.testing.assert_allclose(log.frame["theta"], syn.theta_of(t), atol=1e-6)
    assert any("first time stamp" in n for n in log.meta["notes"])


def test_ulog_one_forward_jump_does_not_freeze_the_attitude(tmp_path):
    raw = syn.write_ulog(tmp_path / "full.ulg").read_bytes()
    us = struct.pack("<Q", syn.START_US + 5_020_000)  # vehicle_attitude and the rates at t = 5.02 s
    path = tmp_path / "jump.ulg"
    path.write_bytes(restamp(raw, us, struct.pack("<Q", syn.START_US + 3_000_000_000)))
    log = read_log(path)
    t = log.frame[schema.TIME].to_numpy()
    assert log.meta["rate_hz"] == 50.0 and t[-1] == pytest.approx(syn.DURATION)
    np.testing.assert_allclose(log.frame["psi"], syn.psi_of(t), atol=1e-4)  # follows to the end
    assert "vehicle_attitude: 1 sample(s) with a damaged time stamp (far from both neighbours, or not finite) " \
           "dropped" in log.meta["notes"]


def test_tlog_one_damaged_arrival_time_changes_nothing(tmp_path):  # the clock is the autopilot's
    raw = syn.write_tlog(tmp_path / "full.tlog").read_bytes()
    stamp = struct.pack(">Q", int(round((1.7e9 + 5.0) * 1e6)))
    path = tmp_path / "jump.tlog"
    path.write_bytes(restamp(raw, stamp, struct.pack(">Q", int(round((1.7e9 + 5.0) * 1e6)) + 2**50)))
    log = read_log(path)
    t = log.frame[schema.TIME].to_numpy()
    assert log.meta["rate_hz"] == 20.0 and t[-1] == pytest.approx(syn.DURATION)
    np.testing.assert_allclose(log.frame["phi"], syn.phi_of(t), atol=1e-6)
    assert not any("damaged time stamp" in n for n in log.meta["notes"]) and not log.frame[schema.REPAIRED].any()


def test_a_rate_that_asks_for_too_many_rows_is_refused(ulog_path):
    with pytest.raises(QuadfddError, match=r"synthetic.ulg: a time base of 10 s at 1e\+06 Hz would hold"):
        read_log(ulog_path, rate_hz=1e6)


def damaged_field(raw: bytes, topic: str, field: bytes, new: bytes) -> bytes:
    """A ULog with one field name of `topic`'s format definition changed (same length)."""
    head = f"{topic}:".encode()
    at = raw.index(head)
    end = raw.index(b"\x00", at) if b"\x00" in raw[at:at + 400] else at + 400
    definition = raw[at:end]
    assert field in definition and len(field) == len(new)
    return raw[:at] + definition.replace(field, new, 1) + raw[end:]


def test_ulog_damaged_field_name_in_an_unused_topic(tmp_path):
    raw = syn.write_ulog(tmp_path / "full.ulg").read_bytes()
    path = tmp_path / "field.ulg"
    path.write_bytes(damaged_field(raw, "vehicle_land_detected", b"uint64_t timestamp;", b"uint64_t timestamq;"))
    from quadfdd.logs.ulog import read_ulog

    raw_log = read_ulog(path, n_motors=4)  # was KeyError: 'timestamp'
    assert "topic(s) without a timestamp field skipped (damaged definitions): vehicle_land_detected" \
        in raw_log.notes
    # pyulog stops reading the data section at that topic's first message: what is left is too short
    with pytest.raises(QuadfddError, match="field.ulg: attitude, rates and motor outputs do not overlap"):
        read_log(path)


def test_ulog_damaged_field_name_in_the_attitude_is_named(tmp_path):
    raw = syn.write_ulog(tmp_path / "full.ulg").read_bytes()
    path = tmp_path / "q.ulg"
    path.write_bytes(damaged_field(raw, "vehicle_attitude", b"float[4] q;", b"float[4] r;"))
    with pytest.raises(QuadfddError, match=r"q.ulg: this ulog log has no attitude .*attitude not read: KeyError"):
        read_log(path)


# ------------------------------------------------------------------------------ the shared logs
@pytest.fixture(scope="module")
def shared_logs():
    names = shared_log_names()
    if not names:
        pytest.skip("../shared/data is absent")
    return {name: shared_log(name) for name in names}


def test_every_shared_log_reads(shared_logs):
    for name, log in shared_logs.items():
        cols = schema.ANGLES + schema.BODY_RATES + schema.voltages() + schema.rotor_speeds()
        assert set(cols) <= set(log.frame), name
        assert np.isfinite(log.frame[cols].to_numpy()).all(), name
        assert log.meta["duration_s"] > 5.0, name
        json.dumps(log.meta)  # the metadata travels as JSON (reports, fleet summaries)


def test_rflymad_onset_and_motor1_efficiency_come_from_rfly_ctrl_lxl(shared_logs):
    from pyulog import ULog

    names = [n for n in shared_logs if n.startswith("rflymad")]
    assert names
    for name in names:
        ulog = ULog(str(DATA / name), message_name_filter_list=["rfly_ctrl_lxl"])
        labels = ulog.get_dataset("rfly_ctrl_lxl").data
        first = np.argmax(labels["mode"] > 0)
        onset = (float(labels["timestamp"][first]) - ulog.start_timestamp) / 1e6
        k = int(re.match(r"rflymad/TestCase_(\d+)_", name).group(1))
        meta = shared_logs[name].meta
        assert meta["fault_onset"] == pytest.approx(onset, abs=1e-9), name
        assert meta["fault"]["efficiency"][0] == pytest.approx(0.1 * (k - 1), abs=1e-6), name
        assert meta["fault"]["components"] == "1", name


def test_px4_sample_esc_rpm_and_angles_against_raw_topics(shared_logs):
    from pyulog import ULog
    from scipy.spatial.transform import Rotation

    name = "px4/sample_px4_events.ulg"
    if name not in shared_logs:
        pytest.skip(f"{name} is absent")
    log = shared_logs[name]
    ulog = ULog(str(DATA / name), message_name_filter_list=["esc_status", "vehicle_attitude"])
    t = log.frame[schema.TIME].to_numpy()
    esc = ulog.get_dataset("esc_status").data
    t_esc = (esc["timestamp"].astype(float) - ulog.start_timestamp) / 1e6
    assert log.meta["esc_rpm"]
    np.testing.assert_allclose(log.frame["Omega1"], np.interp(t, t_esc, np.abs(esc["esc[0].esc_rpm"]) * RPM),
                               rtol=1e-9)
    att = ulog.get_dataset("vehicle_attitude").data
    t_att = (att["timestamp"].astype(float) - ulog.start_timestamp) / 1e6
    q = np.c_[att["q[1]"], att["q[2]"], att["q[3]"], att["q[0]"]]  # scipy wants (x, y, z, w)
    yaw, pitch, roll = Rotation.from_quat(q).as_euler("ZYX").T
    np.testing.assert_allclose(log.frame["theta"], np.interp(t, t_att, pitch), atol=1e-6)
    np.testing.assert_allclose(log.frame["phi"], np.interp(t, t_att, np.unwrap(roll)), atol=1e-6)


def test_ardupilot_voltages_against_raw_messages(shared_logs):
    from pymavlink import DFReader

    name = "ardupilot_cutprop/hover_good_prop_1.BIN"
    if name not in shared_logs:
        pytest.skip(f"{name} is absent")
    log = shared_logs[name]
    reader = DFReader.DFReader_binary(str(DATA / name))
    rcou, bat, params, t0 = [], [], {}, None
    while (m := reader.recv_msg()) is not None:
        if t0 is None and "TimeUS" in m.get_fieldnames():  # the log starts at its first time stamp
            t0 = m.TimeUS
        if m.get_type() == "RCOU":
            rcou.append((m.TimeUS, m.C1))
        elif m.get_type() == "BAT":
            bat.append((m.TimeUS, m.Volt))
        elif m.get_type() == "PARM":
            params[m.Name] = m.Value
    rcou, bat = np.array(rcou, float), np.array(bat, float)
    t = log.frame[schema.TIME].to_numpy()
    u1 = np.clip((rcou[:, 1] - params["RC3_MIN"]) / (params["RC3_MAX"] - params["RC3_MIN"]), 0, 1)
    expected = np.interp(t, (rcou[:, 0] - t0) / 1e6, u1) * np.interp(t, (bat[:, 0] - t0) / 1e6, bat[:, 1])
    assert params["SERVO1_FUNCTION"] == 33  # channel 1 drives motor 1 in this log
    np.testing.assert_allclose(log.frame["V1"], expected, atol=1e-9)


def test_a_motor_channel_missing_from_the_rcou_format_is_refused_not_zero(tmp_path):
    """One byte of RCOU's format record turned its field 'C1' into 'X1': the reader filled the channel with
    zeros, a motor at its minimum all flight, and a healthy hover became 'fault: implausible signals'."""
    from quadfdd.logs.formats import describe_raw, read_raw

    path = syn.write_dataflash(tmp_path / "damaged.bin")
    data = path.read_bytes()
    assert data.count(b"TimeUS,C1,C2,") == 1
    path.write_bytes(data.replace(b"TimeUS,C1,C2,", b"TimeUS,X1,C2,"))
    with pytest.raises(QuadfddError, match="no motor outputs") as info:
        read_log(path)
    assert "RCOU logs no C1 (motor 2)" in str(info.value)  # SERVO1 drives motor 2 here
    raw = read_raw(path, n_motors=None)
    assert "motors" not in raw.streams and "motor outputs (needs RCOU)" in describe_raw(raw)["text"]


@pytest.mark.parametrize("name, value", [("RC3_MAX", 1040.0), ("RC3_MIN", 1800.0), ("RC3_MIN", 7.5e-34)])
def test_a_throttle_range_no_vehicle_arms_with_is_a_damaged_parameter(tmp_path, name, value):
    """One byte of RC3_MAX (2000 read as 1040): every hover command clipped at the maximum, and a healthy hover
    became 'fault'. ArduPilot refuses to arm with an RC channel's MIN above 1300 or MAX below 1700: the reader
    takes its default range instead, and says why."""
    path = syn.write_dataflash(tmp_path / "damaged.bin")
    data = path.read_bytes()
    good = {"RC3_MIN": syn.RC3_MIN, "RC3_MAX": syn.RC3_MAX}[name]
    at = data.index(name.encode()) + 16  # PARM: Name char[16], then Value float
    assert struct.unpack("<f", data[at:at + 4])[0] == good
    path.write_bytes(data[:at] + struct.pack("<f", value) + data[at + 4:])
    log = read_log(path)
    note = next(n for n in log.meta["notes"] if n.startswith("motor commands from RCOU PWM"))
    assert "normalised over 1000..2000 us (default: RC3_MIN/MAX" in note and "damaged parameter" in note, note
    assert log.frame["V1"].max() < 0.99 * log.frame["battery_v"].max()  # the hover commands are not clipped
