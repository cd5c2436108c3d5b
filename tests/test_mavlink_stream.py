"""The live MAVLink reader: message decoding, sample assembly, the stream fed directly from packed
messages (deterministic), and one loopback UDP stream paced by acknowledgement (no share of
datagrams or wall-clock bound asserted)."""

from __future__ import annotations

import socket
import threading

import numpy as np
import pytest

from quadfdd.core.errors import QuadfddError
from quadfdd.vehicle.motor import MotorLag

mavutil = pytest.importorskip("pymavlink.mavutil")
from pymavlink.dialects.v20 import ardupilotmega as ml  # noqa: E402

from mavlink_replay import replay  # noqa: E402
from quadfdd.mavlink.roles import decode  # noqa: E402
from quadfdd.mavlink.stream import SampleAssembler, mavlink_samples  # noqa: E402

MAV = ml.MAVLink(None, srcSystem=1, srcComponent=1)
ARMED = ml.MAV_MODE_FLAG_SAFETY_ARMED


def roll_of(k):
    return 0.01 * k


def pwm_of(k, motor):
    return 1300 + 20 * motor + 2 * k


def battery_mv_of(k):
    return 16000 - 5 * k


def yaw_of(k):
    """Wrapped yaw of a vehicle turning at 0.05 rad per sample from 3.0 rad: passes +pi at k = 3."""
    return float(np.arctan2(np.sin(3.0 + 0.05 * k), np.cos(3.0 + 0.05 * k)))


def messages_of(k, *, esc=False):
    """The messages of round k, the order an autopilot might send them in."""
    out = [MAV.heartbeat_encode(ml.MAV_TYPE_QUADROTOR, ml.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                ARMED if k >= 5 else 0, 0, ml.MAV_STATE_ACTIVE),
           MAV.sys_status_encode(0, 0, 0, 500, battery_mv_of(k), -1, -1, 0, 0, 0, 0, 0, 0),
           MAV.servo_output_raw_encode(k * 20_000, 0, *[pwm_of(k, m) for m in range(1, 5)], 0, 0, 0, 0)]
    if esc:
        rpm = [1000 * m + k for m in range(1, 5)]
        out.append(MAV.esc_telemetry_1_to_4_encode([0] * 4, [0] * 4, [0] * 4, [0] * 4, rpm, [0] * 4))
    out.append(MAV.attitude_encode(1000 + 20 * k, roll_of(k), 0.02, yaw_of(k), 0.1, -0.1, 0.05))
    return out


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class AckedSender(threading.Thread):
    """Sends rounds of messages to 127.0.0.1:port over UDP, one round at a time: the next only when the
    receiver has acknowledged a sample (or after `patience` s), at most `rounds`, then stops."""

    def __init__(self, port: int, rounds: int, patience: float = 1.0):
        super().__init__(daemon=True)
        self.port, self.rounds, self.patience = port, rounds, patience
        self.ack = threading.Event()
        self.done = threading.Event()

    def run(self):
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{self.port}", source_system=1, source_component=1)
        try:
            for k in range(self.rounds):
                if self.done.is_set():
                    break
                self.ack.clear()
                for msg in messages_of(k):
                    conn.mav.send(msg)
                self.ack.wait(self.patience)
        finally:
            conn.close()


def round_of(sample) -> int:
    return int(round(sample["phi"] / 0.01))


def check_sample(s):
    """The values of a sample against those of the round it came from (known from its roll)."""
    k = round_of(s)
    assert s["t"] == pytest.approx(1.0 + k * 0.02)  # the autopilot's clock (time_boot_ms), not arrival
    assert s["theta"] == pytest.approx(0.02) and s["p"] == pytest.approx(0.1)
    assert s["r"] == pytest.approx(0.05) and s["q"] == pytest.approx(-0.1)
    assert s["battery_v"] == pytest.approx(battery_mv_of(k) / 1000)
    for m in range(1, 5):
        u = (pwm_of(k, m) - 1000) / 1000
        assert s[f"V{m}"] == pytest.approx(u * battery_mv_of(k) / 1000)
    assert s["armed"] is (k >= 5)
    assert s["landed"] is None


# ------------------------------------------------------------------- the stream, fed directly
def test_stream_gives_canonical_samples(monkeypatch):
    rounds = 60
    opened = replay(monkeypatch, [m for k in range(rounds) for m in messages_of(k)])
    samples = list(mavlink_samples("udpin:127.0.0.1:14550", timeout=0.2))
    assert len(samples) == rounds and [round_of(s) for s in samples] == list(range(rounds))
    for s in samples:
        check_sample(s)
    yaw = np.array([s["psi"] for s in samples])
    np.testing.assert_allclose(yaw, 3.0 + 0.05 * np.arange(rounds), atol=1e-6)  # continuous through +pi
    assert opened[0].closed


def test_max_samples_stops_early(monkeypatch):
    opened = replay(monkeypatch, [m for k in range(40) for m in messages_of(k)])
    samples = list(mavlink_samples("udpin:127.0.0.1:14550", timeout=0.2, max_samples=5))
    assert [round_of(s) for s in samples] == [0, 1, 2, 3, 4] and opened[0].closed


def test_non_finite_attitude_is_skipped_and_counted(monkeypatch):
    msgs = []
    for k in range(12):
        msgs += messages_of(k)
        if k == 4:  # a NaN yaw, then an inf roll rate, between rounds 4 and 5
            msgs.append(MAV.attitude_encode(1000 + 20 * k + 5, roll_of(k), 0.02, float("nan"), 0.1, -0.1, 0.05))
            msgs.append(MAV.attitude_encode(1000 + 20 * k + 6, roll_of(k), 0.02, yaw_of(k), float("inf"), -0.1, 0.05))
            msgs.append(b"\xfd\x09\x00\x00garbage")  # and a damaged datagram
    replay(monkeypatch, msgs)
    stream = mavlink_samples("udpin:127.0.0.1:14550", timeout=0.2)
    samples = list(stream)
    assert [round_of(s) for s in samples] == list(range(12)) and stream.n_skipped == 2
    yaw = np.array([s["psi"] for s in samples])
    np.testing.assert_allclose(yaw, 3.0 + 0.05 * np.arange(12), atol=1e-6)  # the unwrapping kept no NaN


# ---------------------------------------------------------------------------- real loopback UDP
def test_loopback_udp_paced_by_acknowledgement():
    port = free_udp_port()
    samples_iter = mavlink_samples(f"udpin:127.0.0.1:{port}", timeout=5.0, max_samples=5)
    sender = AckedSender(port, rounds=200)
    sender.start()
    samples = []
    try:
        for s in samples_iter:
            samples.append(s)
            sender.ack.set()
    finally:
        sender.done.set()
        sender.ack.set()
        sender.join(timeout=10)
    assert not sender.is_alive()
    assert len(samples) == 5
    for s in samples:
        check_sample(s)


def test_silence_is_a_clear_error():
    port = free_udp_port()
    with pytest.raises(QuadfddError, match=r"no MAVLink message arrived on udpin:127.0.0.1:\d+ within 0.3 s"):
        list(mavlink_samples(f"udpin:127.0.0.1:{port}", timeout=0.3))


@pytest.mark.parametrize("url, pattern", [("udpin:127.0.0.1:notaport", "cannot open the MAVLink connection"),
                                          ("udpin:127.0.0.1:14550", "timeout must be a positive")])
def test_bad_arguments(url, pattern):
    with pytest.raises(QuadfddError, match=pattern):
        mavlink_samples(url, timeout=0 if "14550" in url else 1.0)


# ------------------------------------------------------------------------- decoding, assembling
def test_decode_units_and_ignored_messages():
    d = decode(MAV.servo_output_raw_encode(0, 0, 1000, 1500, 2000, 2100, 0, 0, 0, 0))
    assert d == {"motors": {"u1": 0.0, "u2": 0.5, "u3": 1.0, "u4": 1.0}}
    assert decode(MAV.servo_output_raw_encode(0, 1, 1500, 1500, 1500, 1500, 0, 0, 0, 0)) == {}  # port 1
    assert decode(MAV.sys_status_encode(0, 0, 0, 0, 65535, -1, -1, 0, 0, 0, 0, 0, 0)) == {}  # unknown voltage
    cells = [4100, 4000, 3900] + [65535] * 7
    bat = decode(MAV.battery_status_encode(0, 0, 0, 0, cells, -1, -1, -1, -1))
    assert bat["battery"]["battery_v"] == pytest.approx(12.0)
    gcs = MAV.heartbeat_encode(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, ARMED, 0, 0)
    assert decode(gcs) == {}
    ext = decode(MAV.extended_sys_state_encode(0, ml.MAV_LANDED_STATE_IN_AIR))
    assert ext == {"landed": {"landed": False}}
    assert decode(MAV.servo_output_raw_encode(0, 0, 1500, 1500, 1500, 1500, 0, 0, 0, 0), pwm_range=(1100, 1900)) \
        == {"motors": {f"u{i}": 0.5 for i in range(1, 5)}}


def test_each_message_type_gives_its_one_role_as_the_assembler_looks_it_up():
    from quadfdd.mavlink.receive import decoder
    from quadfdd.mavlink.roles import FLAG_ROLES, ROLE_DECODERS, ROLE_OF, attitude_values

    assert set(ROLE_OF) == set(ROLE_DECODERS) - {"ATTITUDE"}
    sent = [m for k in (0, 7) for m in messages_of(k, esc=True)] + [
        MAV.attitude_target_encode(5, 0, [0.9, 0.1, 0.2, 0.3], 0, 0, 0, 0.5), MAV.extended_sys_state_encode(0, 1),
        MAV.battery_status_encode(0, 0, 0, 0, [4100] * 3 + [65535] * 7, -1, -1, -1, -1),
        MAV.heartbeat_encode(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, ARMED, 0, 0)]
    light = decoder(None)
    seen = set()
    for msg in sent + [light.decode(m.pack(MAV)) for m in sent]:
        kind, got = msg.get_type(), decode(msg)
        seen.add(kind)
        if kind == "ATTITUDE":  # its tuple: the values of its two roles, in their order
            assert attitude_values(msg) == (*got["attitude"].values(), *got["rates"].values())
            continue
        assert set(got) <= {ROLE_OF[kind]}, kind
        for role, values in got.items():  # flags are booleans: the assembler checks only the others finite
            assert role not in FLAG_ROLES or all(type(v) is bool for v in values.values())
    assert seen == set(ROLE_DECODERS)


def test_assembler_waits_for_motors_and_battery():
    asm = SampleAssembler()
    assert asm.add(MAV.attitude_encode(0, 0, 0, 0, 0, 0, 0)) is None
    asm.add(MAV.servo_output_raw_encode(0, 0, 1500, 1500, 1500, 1500, 0, 0, 0, 0))
    assert asm.add(MAV.attitude_encode(20, 0, 0, 0, 0, 0, 0)) is None  # no battery yet
    asm2 = SampleAssembler(battery_voltage=12.0)  # an assumed voltage lets samples through
    asm2.add(MAV.servo_output_raw_encode(0, 0, 1500, 1500, 1500, 1500, 0, 0, 0, 0))
    sample = asm2.add(MAV.attitude_encode(20, 0, 0, 0, 0, 0, 0))
    assert sample["V1"] == pytest.approx(6.0) and sample["armed"] is None


def test_assembler_rotor_speed_follows_the_motor_step_response():
    model = MotorLag(k_omega=80.0, tau=0.05)
    asm = SampleAssembler(motor_model=model, battery_voltage=10.0)
    asm.add(MAV.servo_output_raw_encode(0, 0, *[1000] * 4, 0, 0, 0, 0))
    assert asm.add(MAV.attitude_encode(0, 0, 0, 0, 0, 0, 0))["Omega1"] == 0.0
    asm.add(MAV.servo_output_raw_encode(0, 0, *[1500] * 4, 0, 0, 0, 0))  # 5 V, first sampled at 10 ms
    assert asm.add(MAV.attitude_encode(10, 0, 0, 0, 0, 0, 0))["Omega3"] == 0.0  # 0 V was held until then
    t = 10
    for step in [10, 30, 20, 40]:  # irregular arrival: the exact exponential must still hold
        t += step
        sample = asm.add(MAV.attitude_encode(t, 0, 0, 0, 0, 0, 0))
        expected = 80.0 * 5.0 * (1 - np.exp(-((t - 10) / 1000) / 0.05))
        assert sample["Omega3"] == pytest.approx(expected, rel=1e-9)
    assert asm.estimated == ["Omega1", "Omega2", "Omega3", "Omega4"]


def test_esc_telemetry_gives_measured_rotor_speeds():
    asm = SampleAssembler()
    for msg in messages_of(7, esc=True):
        sample = asm.add(msg)
    assert asm.estimated == []
    assert sample["Omega2"] == pytest.approx((2000 + 7) * 2 * np.pi / 60)


# ------------------------------------------------------------------ what a real link does
def packets(messages, system=1, component=1):
    """The bytes of `messages` from one sender, sequence numbers counting up as on a link."""
    from quadfdd.mavlink.replay import pack

    sender = ml.MAVLink(None, srcSystem=system, srcComponent=component)
    return [pack(m, sender) for m in messages]


def stream_of(monkeypatch, items, **kw):
    replay(monkeypatch, items)
    stream = mavlink_samples("udpin:127.0.0.1:14550", timeout=0.2, **kw)
    return stream, list(stream)


def test_lost_duplicated_reordered_and_damaged_packets_are_counted(monkeypatch):
    data = packets([m for k in range(40) for m in messages_of(k)])  # 4 packets per round
    rng = np.random.default_rng(0)
    lost = set(rng.choice(np.arange(1, len(data) - 1), 8, replace=False).tolist())
    items = [d for i, d in enumerate(data) if i not in lost]
    burst = items[60:70]
    items[70:70] = burst * 2  # a burst of duplicates: ten packets received twice more
    bad = bytearray(items[100])
    bad[-1] ^= 0xFF  # one packet fails its CRC: undecodable, and a gap in the sequence
    items[100] = bytes(bad)
    items[120], items[121] = items[121], items[120]  # two packets swapped: a gap, then the late one
    stream, samples = stream_of(monkeypatch, items)
    s = stream.summary()
    assert s["undecodable"] == 1 and s["unknown"] == 0
    assert s["duplicates"] == 20  # dropped
    assert s["lost"] == len(lost) + 1  # the damaged packet never arrived either; the late one did
    assert s["packets"] == len(data) - len(lost) - 1
    assert s["out_of_order"] == 0  # no time stamp went back (the swapped pair are of two types)
    att_lost = {i // 4 for i in lost if i % 4 == 3} | {i // 4 for i in [100] if i % 4 == 3}
    assert [round_of(x) for x in samples] == [k for k in range(40) if k not in att_lost]
    for x in samples:  # each sample is its own ATTITUDE's; a lost SERVO_OUTPUT_RAW leaves the last one held
        assert x["t"] == pytest.approx(1.0 + round_of(x) * 0.02) and x["q"] == pytest.approx(-0.1)


def test_out_of_order_attitude_is_dropped_and_time_stays_monotonic(monkeypatch):
    msgs = [m for k in range(30) for m in messages_of(k)]
    att = [i for i, m in enumerate(msgs) if m.get_type() == "ATTITUDE"]
    late = msgs.pop(att[10])  # round 10's ATTITUDE arrives after round 12's
    msgs.insert(att[12], late)
    stream, samples = stream_of(monkeypatch, msgs)
    assert [round_of(x) for x in samples] == [k for k in range(30) if k != 10]
    assert stream.summary()["out_of_order"] == 1 and stream.summary()["lost"] == 0


def test_one_vehicle_other_systems_and_components_ignored(monkeypatch):
    """Vehicle 2 (other values) interleaved with vehicle 1, a gimbal (component 154) of vehicle 1 sending
    ATTITUDE, and a ground station's HEARTBEAT: the samples are vehicle 1's alone, the rest counted."""
    gcs = MAV.heartbeat_encode(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    items = [(255, 190, gcs)]
    n_other = n_gimbal = 0
    for k in range(30):
        items += [(1, 1, m) for m in messages_of(k)]
        other = messages_of(k + 500)  # another roll, battery, PWM: any leak shows in check_sample
        items += [(2, 1, m) for m in other]
        items.append((1, 154, MAV.attitude_encode(1000 + 20 * k + 3, 0.7, 0.0, 0.0, 0.0, 0.0, 0.0)))
        n_other, n_gimbal = n_other + len(other), n_gimbal + 1
    stream, samples = stream_of(monkeypatch, items)
    assert [round_of(x) for x in samples] == list(range(30))
    for x in samples:
        check_sample(x)
    s = stream.summary()
    assert s["system"] == 1 and s["lost"] == 0 and s["duplicates"] == 0
    assert s["ignored"] == {"before_vehicle": 1, "other_systems": {"2": n_other},
                            "other_components": {"154": n_gimbal}}
    stream, samples = stream_of(monkeypatch, items, system=2)  # --system 2: the other vehicle
    assert [round_of(x) for x in samples] == list(range(500, 530))
    assert stream.summary()["ignored"]["other_systems"] == {"1": 30 * 4 + 30, "255": 1}


def test_the_vehicle_is_the_first_autopilot_heartbeat(monkeypatch):
    """Messages before the vehicle's first HEARTBEAT cannot be told apart: ignored and counted."""
    msgs = [m for k in range(6) for m in messages_of(k)]
    early = [m for m in msgs[:4] if m.get_type() != "HEARTBEAT"]  # round 0 without its HEARTBEAT
    stream, samples = stream_of(monkeypatch, early + msgs[4:])
    assert [round_of(x) for x in samples] == [1, 2, 3, 4, 5]
    assert stream.summary()["ignored"]["before_vehicle"] == 3
    assert stream.missing() == []
    stream, samples = stream_of(monkeypatch, [m for m in msgs if m.get_type() != "HEARTBEAT"])
    assert samples == [] and stream.summary()["ignored"]["before_vehicle"] == 6 * 3
    assert stream.missing() == ["a HEARTBEAT from an autopilot (component 1) to choose the vehicle; or give --system N"]


def setpoint_of(k):
    """ATTITUDE_TARGET of round k (yaw setpoint 0.3 + 0.001 k)."""
    from quadfdd.mavlink.replay import quaternion

    return MAV.attitude_target_encode(1000 + 20 * k, 0, quaternion(0.3 + 0.001 * k, 0.0, 0.0), 0, 0, 0, 0.5)


def with_setpoints(rounds, sent):
    out = []
    for k in range(rounds):
        msgs = messages_of(k)
        if k in sent:
            msgs.insert(-1, setpoint_of(k))
        out += msgs
    return out


def test_setpoints_held_and_waited_for(monkeypatch):
    """The first ATTITUDE_TARGET lost, then setpoints at a fifth of the attitude rate: samples wait for
    the first, then each carries the last setpoint (held up to 1 s of autopilot time)."""
    sent = set(range(7, 200, 5))
    stream, samples = stream_of(monkeypatch, with_setpoints(200, sent), needs_setpoint=True)
    assert [round_of(x) for x in samples] == list(range(7, 200))
    for x in samples:
        k = round_of(x)
        held = max(j for j in sent if j <= k)
        assert x["psi_ref"] == pytest.approx(float(np.unwrap([x["psi"], 0.3 + 0.001 * held])[1]), abs=1e-6)
    assert stream.summary()["withheld"] == {"incomplete": 0, "no_setpoint_yet": 7, "stale_setpoint": 0}
    # setpoints stop at round 100: held for 1 s (50 rounds at 20 ms), then the samples are withheld
    stream, samples = stream_of(monkeypatch, with_setpoints(200, set(range(100))), needs_setpoint=True)
    assert [round_of(x) for x in samples] == list(range(0, 150))
    assert stream.summary()["withheld"]["stale_setpoint"] == 50
    # a model without setpoints takes every sample, with the setpoint when one is held
    stream, samples = stream_of(monkeypatch, with_setpoints(20, {7}))
    assert [("psi_ref" in x) for x in samples] == [False] * 7 + [True] * 13


def test_no_setpoint_at_all_is_said_after_the_wait(monkeypatch):
    msgs = [m for k in range(400) for m in messages_of(k)]  # 8 s of samples at 50 Hz, no ATTITUDE_TARGET
    replay(monkeypatch, msgs)
    with pytest.raises(QuadfddError, match=r"no ATTITUDE_TARGET in 5 s of otherwise complete samples \(252\)"):
        list(mavlink_samples("udpin:127.0.0.1:14550", timeout=0.2, needs_setpoint=True, setpoint_wait_s=5.0))
    replay(monkeypatch, msgs)
    stream = mavlink_samples("udpin:127.0.0.1:14550", timeout=0.2, needs_setpoint=True, setpoint_wait_s=10.0)
    assert list(stream) == [] and stream.missing() == ["ATTITUDE_TARGET (the attitude setpoint the model needs)"]


def test_missing_roles_are_named(monkeypatch):
    msgs = [m for k in range(5) for m in messages_of(k) if m.get_type() != "SERVO_OUTPUT_RAW"]
    stream, samples = stream_of(monkeypatch, msgs)
    assert samples == [] and stream.missing() == ["SERVO_OUTPUT_RAW (port 0: the motor outputs)"]
    assert stream.summary()["withheld"]["incomplete"] == 5


def test_rate_is_the_median_interval_of_the_time_stamps():
    """50 Hz with ±20 % jitter of each interval and 5 % of the ATTITUDE messages lost: the median of
    the last 64 intervals stays within a few % of 50 Hz (the mean interval would be 5 % long)."""
    rng = np.random.default_rng(1)
    asm = SampleAssembler(battery_voltage=12.0)
    asm.add(MAV.servo_output_raw_encode(0, 0, 1500, 1500, 1500, 1500, 0, 0, 0, 0))
    assert asm.rate_hz is None
    t = 1000.0
    for k in range(400):
        t += 20.0 * rng.uniform(0.8, 1.2)
        if rng.random() < 0.05:
            continue
        asm.add(MAV.attitude_encode(int(round(t)), 0, 0, 0, 0, 0, 0))
        if k == 10:
            assert asm.rate_hz is None  # fewer than 16 intervals
    assert asm.rate_hz == pytest.approx(50.0, rel=0.05)


def test_a_damaged_link_with_late_slow_setpoints_still_gives_samples(monkeypatch):
    """30 % of the packets fail their CRC, setpoints come at a fifth of the attitude rate from round 12:
    the stream waits for the first setpoint, then holds each one; every damaged packet is counted."""
    rng = np.random.default_rng(4)
    data = packets(with_setpoints(300, set(range(12, 300, 5))))
    damaged = rng.random(len(data)) < 0.3
    items = []
    for d, bad in zip(data, damaged):
        if bad:
            d = bytearray(d)
            d[-2] ^= 0x5A  # the CRC's low byte
        items.append(bytes(d))
    stream, samples = stream_of(monkeypatch, items, needs_setpoint=True)
    s = stream.summary()
    assert s["undecodable"] == int(damaged.sum()) and s["packets"] == len(data) - int(damaged.sum())
    assert s["lost"] == int(damaged[1:].sum()) - int(damaged[-1])  # a damaged first or last packet leaves no gap
    assert len(samples) > 100 and all("psi_ref" in x for x in samples)
    assert s["withheld"]["no_setpoint_yet"] >= 12 * 0.5 and s["non_finite"] == 0


def test_a_restarted_autopilot_clock_goes_on(monkeypatch):
    """The autopilot reboots after round 29 (time_boot_ms from 200 ms again): one late-looking ATTITUDE is
    dropped, the next restarts the clock, and time goes on one period after the last sample."""
    msgs = [m for k in range(30) for m in messages_of(k)]
    for k in range(30, 60):
        for m in messages_of(k):
            if m.get_type() == "ATTITUDE":
                m.time_boot_ms = 200 + 20 * (k - 30)
            msgs.append(m)
    stream, samples = stream_of(monkeypatch, msgs)
    assert [round_of(x) for x in samples] == [k for k in range(60) if k != 30]
    t = np.array([x["t"] for x in samples])
    np.testing.assert_allclose(t[:30], 1.0 + 0.02 * np.arange(30))
    np.testing.assert_allclose(t[30:], 1.58 + 0.02 * np.arange(1, 30))  # 1.60 for round 31, 20 ms steps
    s = stream.summary()
    assert s["clock_restarts"] == 1 and s["out_of_order"] == 1


def test_a_wrapping_autopilot_clock_goes_on(monkeypatch):
    """time_boot_ms is a uint32 of ms: shifted so that it wraps past 2**32 at round 30, every sample is
    kept and time goes on in 20 ms steps (the wrap counted, nothing out of order)."""
    msgs = []
    for k in range(60):
        for m in messages_of(k):
            if hasattr(m, "time_boot_ms"):
                m.time_boot_ms = (m.time_boot_ms + 2**32 - 1000 - 20 * 30) % 2**32
            msgs.append(m)
    stream, samples = stream_of(monkeypatch, msgs)
    assert [round_of(x) for x in samples] == list(range(60))
    np.testing.assert_allclose(np.diff([x["t"] for x in samples]), 0.02, atol=1e-9)
    s = stream.summary()
    assert s["clock_wraps"] == 1 and s["out_of_order"] == 0 and s["clock_restarts"] == 0


def test_one_attitude_far_ahead_of_the_clock_is_dropped_and_a_jumped_clock_goes_on(monkeypatch):
    """Round 20's ATTITUDE carries a time 10 000 s ahead (one damaged stamp): it is dropped and the clock goes
    on, no restart; after round 40 the clock jumps 3 s (a long gap of the link): the first ATTITUDE after it
    is dropped, and time goes on from the second, unshifted."""
    msgs = []
    for k in range(60):
        for m in messages_of(k):
            if m.get_type() == "ATTITUDE" and k == 20:
                m.time_boot_ms += 10_000_000
            elif hasattr(m, "time_boot_ms") and k > 40:
                m.time_boot_ms += 3000
            msgs.append(m)
    stream, samples = stream_of(monkeypatch, msgs)
    assert [round_of(x) for x in samples] == [k for k in range(60) if k not in (20, 41)]
    np.testing.assert_allclose([x["t"] for x in samples], [1.0 + 0.02 * k + 3.0 * (k > 40) for k in range(60)
                                                           if k not in (20, 41)])
    s = stream.summary()
    assert s["clock_restarts"] == 0 and s["out_of_order"] == 2


@pytest.mark.parametrize("mav_type, said", [(ml.MAV_TYPE_FIXED_WING, "not scored: it is a plane (HEARTBEAT type 1"),
                                            (ml.MAV_TYPE_HELICOPTER, "not scored: it is a helicopter"),
                                            (ml.MAV_TYPE_HEXAROTOR, "has 6 motors (HEARTBEAT type 13 (hexarotor)) "
                                                                    "but the model 4")])
def test_a_stream_of_another_vehicle_is_refused_by_its_heartbeat(mav_type, said):
    asm = SampleAssembler(4)
    with pytest.raises(QuadfddError) as info:
        asm.add(MAV.heartbeat_encode(mav_type, ml.MAV_AUTOPILOT_ARDUPILOTMEGA, ARMED, 0, ml.MAV_STATE_ACTIVE))
    assert said in str(info.value)
    assert SampleAssembler(6).add(MAV.heartbeat_encode(ml.MAV_TYPE_HEXAROTOR, ml.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                       ARMED, 0, ml.MAV_STATE_ACTIVE)) is None
