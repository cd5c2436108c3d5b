"""Every airframe named or refused: the vehicle a log describes (ArduPilot FRAME_CLASS / FRAME_TYPE and
firmware, PX4 MAV_TYPE, a tlog's HEARTBEAT type) chooses the motors read; hexa- and octocopters are
scored with their own motors, everything that is not a multirotor is refused by name in one line.

The refused logs are the shared ones with their parameters edited (`dataflash_edit`, a ULog's MAV_TYPE
patched in place); the hexacopter is `multirotor_sim`'s, mixed by ArduPilot's own factors."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from click.testing import CliRunner

import multirotor_sim
import synthetic_logs as syn
from dataflash_edit import DataFlashLog
from quadfdd.cli import main
from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.logs.read import read_log
from quadfdd.vehicle.airframe import ARDUPILOT_MATRICES, airframe_preset, quad_x
from shared_data import DATA, NOT_MULTIROTORS

pytest.importorskip("pymavlink")
AP_LOG = DATA / "ardupilot_cutprop" / "hover_good_prop_1.BIN"
PX4_LOG = DATA / "rflymad" / "TestCase_1_1000000000.ulg"
shared = pytest.mark.skipif(not AP_LOG.is_file(), reason="shared logs not present")


@pytest.mark.parametrize("key", sorted(ARDUPILOT_MATRICES))
def test_each_ardupilot_table_gives_ardupilots_own_mixer_factors(key):
    name, motors = ARDUPILOT_MATRICES[key]
    m = airframe_preset(name).torque_matrix(1.0, 1.0)  # rows yaw, pitch, roll; arms of 0.25 m
    a = np.radians([angle for angle, _ in motors])
    # AP_MotorsMatrix::add_motor: roll factor cos(angle + 90°), pitch factor cos(angle); the yaw factor as given
    np.testing.assert_allclose(m[2] / 0.25, np.cos(a + np.pi / 2), atol=1e-12)
    np.testing.assert_allclose(m[1] / 0.25, np.cos(a), atol=1e-12)
    np.testing.assert_array_equal(m[0], [yaw for _, yaw in motors])


def test_the_tables_match_a_second_transcription_and_the_hand_written_quad_x():
    for frame, motors in multirotor_sim.FRAMES.items():  # typed separately from ArduPilot's source
        assert tuple(ARDUPILOT_MATRICES[frame][1]) == motors
    assert airframe_preset("quad-x") == quad_x()
    hexa = airframe_preset("hexa-x")
    assert hexa.n_motors == 6 and hexa.motor_names[4] == "front-right" and hexa.spin[0] == 1  # motor 1 right, CW


def _edited_ardupilot(tmp_path, name, params=None, firmware=None):
    log = DataFlashLog(AP_LOG.read_bytes())
    params = params or {}

    def param(m):
        key = m["Name"].rstrip(b"\0").decode()
        return {**m, "Value": float(params[key])} if key in params else m

    log.edit("PARM", param)
    if firmware:
        log.edit("MSG", lambda m: {**m, "Message": m["Message"].replace(b"ArduCopter", firmware.encode())})
    path = tmp_path / name
    path.write_bytes(log.to_bytes())
    return path


@shared
@pytest.mark.parametrize("params, firmware, said", [
    ({"FRAME_CLASS": 6}, None, "it is a helicopter (FRAME_CLASS 6 (heli))"),
    ({"FRAME_CLASS": 13}, None, "it is a helicopter (FRAME_CLASS 13 (heliquad))"),
    ({}, "ArduPlane", "it is a plane (ArduPlane)"),
    ({}, "ArduRover", "it is a rover"),
    ({"FRAME_CLASS": 7}, None, "motor layout is not known here (FRAME_CLASS 7 (tri)"),
    ({"FRAME_CLASS": 2}, None, "has 6 motors but its SERVOn_FUNCTION parameters drive motors 1..4"),
])
def test_an_ardupilot_log_of_another_vehicle_is_refused_by_name(tmp_path, params, firmware, said):
    path = _edited_ardupilot(tmp_path, "other.BIN", params, firmware)
    with pytest.raises(QuadfddError) as info:
        read_log(path)
    assert str(info.value).startswith("other.BIN: ") and said in str(info.value) and "\n" not in str(info.value)
    out = CliRunner().invoke(main, ["log", str(path), "-q"])
    assert out.exit_code == 1 and said in out.output


@shared
def test_the_shared_quad_reads_as_the_quad_x_its_parameters_describe():
    log = read_log(AP_LOG)
    assert log.airframe == quad_x() and log.meta["vehicle"]["evidence"] == "FRAME_CLASS 1 (quad), FRAME_TYPE 1 (X)"


def _patched_ulog(tmp_path, mav_type):
    data = bytearray(PX4_LOG.read_bytes())
    key = b"int32_t MAV_TYPE"
    at = data.index(key) + len(key)  # the parameter's value follows its key (ULog 'P' message)
    data[at:at + 4] = struct.pack("<i", mav_type)
    path = tmp_path / f"mav_type_{mav_type}.ulg"
    path.write_bytes(bytes(data))
    return path


@pytest.mark.skipif(not PX4_LOG.is_file(), reason="shared logs not present")
@pytest.mark.parametrize("mav_type, said", [(1, "it is a plane (MAV_TYPE 1 (fixed wing))"),
                                            (4, "it is a helicopter (MAV_TYPE 4 (helicopter))"),
                                            (22, "it is a VTOL (MAV_TYPE 22 (VTOL fixed-rotor))"),
                                            (13, "multirotor whose motor layout is not known here")])
def test_a_px4_log_of_another_vehicle_is_refused_by_name(tmp_path, mav_type, said):
    with pytest.raises(QuadfddError) as info:
        read_log(_patched_ulog(tmp_path, mav_type))
    assert said in str(info.value)


@pytest.mark.skipif(not PX4_LOG.is_file(), reason="shared logs not present")
def test_a_hexarotor_without_a_known_layout_reads_with_the_airframe_given(tmp_path):
    path = _patched_ulog(tmp_path, 13)
    assert "give --airframe" in str(pytest.raises(QuadfddError, read_log, path).value)
    log = read_log(path, airframe="hexa-x")
    assert log.n_motors == 6 and "V6" in log.frame
    with pytest.raises(QuadfddError, match="has 6 motors .* but the airframe quad-x has 4"):
        read_log(path, airframe="quad-x")


@pytest.mark.parametrize("mav_type, said", [(1, "it is a plane (HEARTBEAT type 1"),
                                            (10, "it is a rover (HEARTBEAT type 10")])
def test_a_tlog_of_another_vehicle_is_refused_by_its_heartbeat(tmp_path, mav_type, said):
    with pytest.raises(QuadfddError) as info:
        read_log(syn.write_tlog(tmp_path / "other.tlog", mav_type=mav_type))
    assert said in str(info.value)


def test_shared_logs_of_other_vehicles_are_refused():
    for name, said in NOT_MULTIROTORS.items():
        if (DATA / name).is_file():
            with pytest.raises(QuadfddError, match=rf": it is a {said.split(' ')[0]} .*only multirotors are scored"):
                read_log(DATA / name)


@pytest.mark.parametrize("frame", [(2, 1), (3, 1)])
def test_hexa_and_octo_logs_read_every_motor_of_their_frame(tmp_path, frame):
    path = multirotor_sim.write_dataflash(tmp_path / "multi.BIN", 0, frame, duration=5.0)
    log = read_log(path)
    n = {2: 6, 3: 8}[frame[0]]
    assert log.n_motors == n and log.airframe.name == {2: "hexa-x", 3: "octo-x"}[frame[0]]
    u = multirotor_sim.hover_signals(0, frame, duration=5.0)["u"]
    t = log.frame[schema.TIME].to_numpy()
    for i in range(n):  # RCOU PWM is rounded to 1 us
        expected = np.interp(t, np.arange(len(u)) / multirotor_sim.RATE, u[:, i]) * multirotor_sim.BATTERY
        np.testing.assert_allclose(log.frame[f"V{i + 1}"], expected, atol=2e-3 * multirotor_sim.BATTERY)


def test_a_hexacopter_with_motor_5_stopped_is_a_fault_of_motor_5(tmp_path):
    from quadfdd.flight.model import FlightFDD

    good = read_log(multirotor_sim.write_dataflash(tmp_path / "good.BIN", 1, duration=45.0))
    model = FlightFDD().fit([good])
    for eff in (0.0, 0.5):  # stopped (its command pinned at the maximum), then half its thrust
        bad = read_log(multirotor_sim.write_dataflash(tmp_path / "bad.BIN", 2, duration=30.0, fault_at=20.0,
                                                      motor=5, eff=eff))
        score = model.diagnose(bad)
        assert score.status == "fault" and score.components == [5], (eff, score.verdict)
        assert score.first_alarm_s >= 20.0


def test_px4_parameters_give_the_geometry_or_say_they_disagree():
    from quadfdd.vehicle.frames import px4_vehicle, same_layout

    quad = {"MAV_TYPE": 2, "CA_ROTOR_COUNT": 4, **{f"PWM_MAIN_FUNC{i}": 100 + i for i in range(1, 5)}}
    for i, (x, y, km) in enumerate([(0.15, 0.25, 0.05), (-0.15, -0.19, 0.05), (0.15, -0.25, -0.05),
                                    (-0.15, 0.19, -0.05)]):  # PX4 SITL's asymmetric quad: still quad-x
        quad.update({f"CA_ROTOR{i}_PX": x, f"CA_ROTOR{i}_PY": y, f"CA_ROTOR{i}_KM": km})
    assert px4_vehicle(quad).airframe == quad_x()
    assert "drive motors 1..6" in px4_vehicle({**quad, "PWM_MAIN_FUNC5": 105, "PWM_MAIN_FUNC6": 106}).refusal
    hexa = {"MAV_TYPE": 13, "CA_ROTOR_COUNT": 6}
    angles = [90, -90, -30, 150, 30, -150]  # ArduPilot's hexa X, as a PX4 geometry
    spins = [1, -1, 1, -1, -1, 1]
    for i, (a, s) in enumerate(zip(angles, spins)):
        hexa.update({f"CA_ROTOR{i}_PX": 0.3 * np.cos(np.radians(a)), f"CA_ROTOR{i}_PY": 0.3 * np.sin(np.radians(a)),
                     f"CA_ROTOR{i}_KM": -0.05 * s})  # KM > 0: counter-clockwise (spin -1)
    got = px4_vehicle(hexa).airframe
    assert got.n_motors == 6 and same_layout(got, airframe_preset("hexa-x"))


def _px4_quad(**changed):
    """PX4 SITL's asymmetric quad (MAV_TYPE 2, CA_ROTOR*), with `changed` parameters."""
    quad = {"MAV_TYPE": 2, "CA_ROTOR_COUNT": 4}
    for i, (x, y, km) in enumerate([(0.1515, 0.245, 0.05), (-0.1515, -0.188, 0.05), (0.1515, -0.245, -0.05),
                                    (-0.1515, 0.188, -0.05)]):
        quad.update({f"CA_ROTOR{i}_PX": x, f"CA_ROTOR{i}_PY": y, f"CA_ROTOR{i}_KM": km})
    return {**quad, **changed}


@pytest.mark.parametrize("changed, why", [
    ({"CA_ROTOR_COUNT": 2_000_000_000}, "CA_ROTOR_COUNT 2e+09 is not a rotor count PX4 takes (1..12)"),
    ({"CA_ROTOR_COUNT": 13}, "CA_ROTOR_COUNT 13 is not a rotor count"),
    ({"CA_ROTOR_COUNT": -1}, "CA_ROTOR_COUNT -1 is not a rotor count"),
    ({"CA_ROTOR1_PX": 1e30}, "rotor 1 sits at (1e+30, -0.188) m (CA_ROTOR1_PX/PY), further than 5 m"),
    ({"CA_ROTOR1_PY": 0.188, "CA_ROTOR3_KM": 0.05}, "rotors 1 and 3 sit at the same place with the same spin"),
    ({"CA_ROTOR1_PY": 0.188}, "hover only with thrusts of 0.23 to 1.77 times the even share"),
    ({"CA_ROTOR2_KM": 0.05}, "hover only with thrusts of 0.00 to 2.00 times the even share"),  # three spin one way
    ({"CA_ROTOR0_PX": 0.0, "CA_ROTOR1_PX": 0.0, "CA_ROTOR2_PX": 0.0, "CA_ROTOR3_PX": 0.0},
     "no torque about every axis"),
    ({"CA_ROTOR2_KM": 0.0}, "CA_ROTORi_KM is 0"),
])
def test_a_damaged_px4_rotor_geometry_is_named_and_never_a_made_up_frame(changed, why):
    """A ULog has no checksum: CA_ROTOR_COUNT of 2e9 made the reader build 2e9 parameter names ('ran out of memory'),
    a flipped spin or a moved rotor was scored as a custom frame 'px4-ca-4'. A quadrotor falls back to quad-x with
    the reason; a hexarotor, whose PX4 motor order has no preset here, is refused with it."""
    from quadfdd.vehicle.frames import px4_vehicle

    assert px4_vehicle(_px4_quad()).airframe == quad_x()
    got = px4_vehicle(_px4_quad(**changed))
    assert got.airframe == quad_x() and got.refusal is None
    assert "its control allocation is not physical, a damaged parameter, not used: " in got.evidence
    assert why in got.evidence, got.evidence
    hexa = px4_vehicle(_px4_quad(**changed, MAV_TYPE=13))
    assert hexa.airframe is None and why in hexa.refusal


@pytest.mark.parametrize("changed, said", [
    ({"MAV_TYPE": 3, "CA_ROTOR2_KM": 0.05}, "its MAV_TYPE 3 (coaxial) is no multirotor but its control allocation "
     "places a multirotor's rotors that are not physical (its rotors hover only with thrusts of 0.00 to 2.00"),
    ({"MAV_TYPE": 3, "PWM_MAIN_FUNC6": 106}, "places a multirotor's rotors (4) and its output functions"),
    ({"MAV_TYPE": 3, "CA_AIRFRAME": 11}, "it is a coaxial helicopter (MAV_TYPE 3 (coaxial))"),  # PX4's coaxial heli
    ({"MAV_TYPE": 3, "CA_ROTOR_COUNT": 0}, "it is a coaxial helicopter (MAV_TYPE 3 (coaxial))"),
    ({"MAV_TYPE": 22}, "it is a VTOL (MAV_TYPE 22 (VTOL fixed-rotor))"),  # a VTOL's lift rotors: no disagreement
])
def test_a_mav_type_of_no_multirotor_beside_a_multirotors_allocation_names_both(changed, said):
    """MAV_TYPE 2 read as 3 refused a quad as a coaxial helicopter although its control allocation (CA_AIRFRAME 0,
    CA_ROTOR*) places a quad's rotors: a physical geometry is used, the disagreement named; one that is not, or
    output functions that disagree too, refuse the log naming both; an allocation of another airframe, none, or a
    VTOL's lift rotors leave the MAV_TYPE's refusal as it was."""
    from quadfdd.vehicle.frames import px4_vehicle

    used = px4_vehicle(_px4_quad(MAV_TYPE=3, CA_AIRFRAME=0))
    assert used.airframe == quad_x() and used.refusal is None
    assert "its MAV_TYPE 3 (coaxial) is no multirotor but its control allocation places a multirotor's rotors, " \
           "physical ones: the MAV_TYPE taken as a damaged parameter" in used.evidence, used.evidence
    got = px4_vehicle(_px4_quad(**changed))
    assert got.airframe is None and said in got.refusal, got.refusal


EVENTS = DATA / "px4" / "sample_px4_events.ulg"


def _set_ulog_param(raw: bytes, name: str, code: str, value) -> bytes:
    """`raw` with the ULog's initial parameter `name` set to `value`: its 'P' message holds the key length, the key
    ('int32_t NAME' or 'float NAME') and the value, packed as `code`."""
    key = ("int32_t " if code == "<i" else "float ") + name
    i = raw.find(bytes([len(key)]) + key.encode())
    assert i > 0 and raw[i - 1:i] == b"P", name
    at = i + 1 + len(key)
    return raw[:at] + struct.pack(code, value) + raw[at + 4:]


@pytest.mark.skipif(not EVENTS.is_file(), reason="shared logs not present")
@pytest.mark.parametrize("name, code, value", [("CA_ROTOR_COUNT", "<i", 2_000_000_000), ("CA_ROTOR2_KM", "<f", 0.05)])
def test_a_damaged_rotor_parameter_of_a_real_ulog_reads_as_quad_x_with_the_reason(tmp_path, name, code, value):
    path = tmp_path / "damaged.ulg"
    path.write_bytes(_set_ulog_param(EVENTS.read_bytes(), name, code, value))
    log = read_log(path)
    assert log.airframe == quad_x() and read_log(EVENTS).airframe == quad_x()
    (note,) = [n for n in log.meta["notes"] if n.startswith("airframe quad-x")]
    assert "its control allocation is not physical, a damaged parameter, not used" in note, note


@pytest.mark.skipif(not EVENTS.is_file(), reason="shared logs not present")
def test_a_damaged_mav_type_of_a_real_ulog_reads_its_rotor_geometry(tmp_path):
    path = tmp_path / "damaged.ulg"
    path.write_bytes(_set_ulog_param(EVENTS.read_bytes(), "MAV_TYPE", "<i", 3))  # a quadrotor's 2 read as coaxial
    log = read_log(path)
    assert log.airframe == quad_x()
    (note,) = [n for n in log.meta["notes"] if n.startswith("airframe quad-x")]
    assert "its MAV_TYPE 3 (coaxial) is no multirotor" in note and "the MAV_TYPE taken as a damaged" in note, note


@shared
@pytest.mark.parametrize("value", [-1.0, 99.0, 1.5, 1e30, float("nan")])
def test_a_frame_class_ardupilot_does_not_have_is_a_damaged_parameter(tmp_path, value):
    """One byte of FRAME_CLASS (1 read as -1) refused a healthy quad as 'a vehicle of an unknown frame class, not a
    multirotor'; a value outside ArduPilot's enum is a damaged parameter: the SERVOn_FUNCTION parameters' four
    motors read as quad-x, the note saying why (six would be refused, naming them). A NaN is one too (the reader
    dropped it, and the log 'named no vehicle')."""
    from quadfdd.vehicle.frames import ardupilot_vehicle

    log = read_log(_edited_ardupilot(tmp_path, "damaged.BIN", {"FRAME_CLASS": value}))
    assert log.airframe == quad_x()
    assert any(n.startswith("airframe taken as quad-x: FRAME_CLASS") and "no frame class ArduPilot has (0..17): a "
               "damaged parameter, not used" in n for n in log.meta["notes"]), log.meta["notes"]
    assert ("parameter(s) FRAME_CLASS: not a number (a damaged parameter), not used" in log.meta["notes"]) \
        == math.isnan(value)
    for v in (value, float("nan")):
        hexa = ardupilot_vehicle({"FRAME_CLASS": v, **{f"SERVO{i}_FUNCTION": 32.0 + i for i in range(1, 7)}})
        assert hexa.airframe is None and "drive 6 motors" in hexa.refusal
