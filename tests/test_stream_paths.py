"""The live stream's fast paths give what its per-message path gives: a link's datagrams (several vehicles,
a gimbal, packets lost, repeated, reordered, bit flips, junk, a restarted clock), parsed by the light
decoder (its plain loop and its compiled frame scan, or lazily: `Frames`) and handed over a datagram at a time
(`SampleStream`, `Vehicles.feed`), assemble the same samples, sample for sample, with the same counts as
pymavlink's decoding of each datagram fed one message at a time through `Vehicles.admit` and `add`; the
same for MAVLink 1 and signed frames and unknown message ids, and for one vehicle's stream (`Link` and
`SampleAssembler` without `Vehicles`)."""

from __future__ import annotations

import math
import random
from collections import Counter

import pytest

import flight_sim as fs

pytest.importorskip("pymavlink.mavutil")
from pymavlink.dialects.v20 import ardupilotmega as ml  # noqa: E402

from quadfdd.core.errors import QuadfddError  # noqa: E402
from quadfdd.mavlink import replay as mr  # noqa: E402
from quadfdd.mavlink.link import Link  # noqa: E402
from quadfdd.mavlink.receive import DatagramSource, SampleStream, parse_datagram  # noqa: E402
from quadfdd.mavlink.roles import MESSAGES  # noqa: E402
from quadfdd.mavlink.stream import SampleAssembler  # noqa: E402
from quadfdd.mavlink.vehicles import Vehicles, vehicle_stream  # noqa: E402
from quadfdd.mavlink.wire import Decoder  # noqa: E402


class _Closed:
    def close(self):
        pass


def unknown_frame(sender, rng) -> bytes:
    """A MAVLink 2 frame of an id the dialect does not know (no CRC_EXTRA: its CRC is not checked)."""
    payload = bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 12)))
    msgid = 0xABCDE
    head = bytes([0xFD, len(payload), 0, 0, sender.seq, sender.srcSystem, sender.srcComponent,
                  msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16])
    sender.seq = (sender.seq + 1) % 256
    return head + payload + bytes(rng.getrandbits(8) for _ in range(2))


def link_datagrams(seed: int, protocols: bool = False) -> list[bytes]:
    """Three vehicles and a gimbal (system 2's component 154) on one link, one datagram per vehicle and
    round, damaged at random; system 1's clock restarts halfway. With `protocols`: system 1 signs its
    frames, system 3 sends MAVLink 1, and now and then a vehicle sends a message of an unknown id."""
    rng = random.Random(seed)
    frame = fs.hover_frame(4, duration=6.0, fault_at=3.0)
    rounds = list(mr.frame_rounds(frame, 4))
    restarted = list(mr.frame_rounds(frame.assign(t=frame["t"] - frame["t"].iloc[0] + 0.02), 4))
    timed = []
    for system, component in ((1, 1), (2, 1), (3, 1), (2, 154)):
        sender = ml.MAVLink(None, srcSystem=system, srcComponent=component)
        if protocols and system == 1:
            sender.signing.secret_key, sender.signing.sign_outgoing = bytes(range(32)), True
        flight = rounds + restarted[:100] if system == 1 else rounds
        for k, (_, msgs) in enumerate(flight):
            if component != 1:  # a gimbal: its own ATTITUDE, no autopilot's HEARTBEAT
                msgs = [m for m in msgs if m.get_type() != "HEARTBEAT"]
            if protocols and system == 3:
                frames = []
                for m in msgs:
                    frames.append(m.pack(sender, force_mavlink1=True))
                    sender.seq = (sender.seq + 1) % 256  # (pack does not advance it; mr.pack does)
            else:
                frames = [mr.pack(m, sender) for m in msgs]
            if protocols and rng.random() < 0.03:
                frames.insert(rng.randrange(len(frames) + 1), unknown_frame(sender, rng))
            timed.append((k + 0.1 * system + 0.01 * component, frames))
    timed.sort(key=lambda x: x[0])
    out = []
    for _, frames in timed:
        frames = [f for f in frames if rng.random() > 0.04]  # lost
        if frames and rng.random() < 0.05:
            frames.append(rng.choice(frames))  # repeated
        if rng.random() < 0.05:
            rng.shuffle(frames)  # reordered
        data = bytearray(b"".join(frames))
        if data and rng.random() < 0.1:
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)  # a bit flip
        if rng.random() < 0.05:
            data += bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 20)))  # junk
        if data:
            out.append(bytes(data))
    for i in range(5, len(out) - 1, 97):  # datagrams out of order
        out[i], out[i + 1] = out[i + 1], out[i]
    return out


def plain(sample) -> list:
    return sorted((k, "nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in sample.items())


def fed_by_datagram(datagrams, parse, compiled=None, lazy=None):
    """(system, sample) of the live path, and the vehicles' summaries (`compiled`: the links in arrays, by
    compiled code; None: where numba is installed)."""
    vehicles = Vehicles("all", SampleAssembler(4), compiled=compiled)
    stream = SampleStream(_Closed(), "test", vehicles, 1.0, None, vehicles, recorded=True, wanted=MESSAGES)
    stream.source = DatagramSource(datagrams, parse, ('10.0.0.2', 14550), lazy)
    got = [(system, plain(s)) for system, s in stream]
    return got, {k: vehicle_stream(stream, k).summary() for k in vehicles.links} | {"link": vehicles.summary()}


def fed_by_message(datagrams):
    """The same, decoded by pymavlink and fed one message at a time through `admit` and `add` of the `Link`
    objects (the reference)."""
    vehicles = Vehicles("all", SampleAssembler(4), compiled=False)
    stream = SampleStream(_Closed(), "test", vehicles, 1.0, None, vehicles, recorded=True, wanted=MESSAGES)
    got = []
    for data in datagrams:
        for msg in parse_datagram(ml.MAVLink(None), data):
            if vehicles.admit(msg, 0.0, ("10.0.0.2", 14550)) and msg.get_type() in MESSAGES:
                out = vehicles.add(msg)
                if out is not None:
                    got.append((out[0], plain(out[1])))
    return got, {k: vehicle_stream(stream, k).summary() for k in vehicles.links} | {"link": vehicles.summary()}


def one_vehicle_by_datagram(datagrams, parse, system, lazy=None):
    """The samples and summary of one vehicle's stream (`Link` and `SampleAssembler`, no `Vehicles`)."""
    stream = SampleStream(_Closed(), "test", SampleAssembler(4), 1.0, None, Link(system), recorded=True,
                          wanted=MESSAGES)
    stream.source = DatagramSource(datagrams, parse, ("10.0.0.2", 14550), lazy)
    return [plain(s) for s in stream], stream.summary()


def one_vehicle_by_message(datagrams, system):
    """The same, decoded by pymavlink and fed one message at a time through `Link.admit` and `add`."""
    stream = SampleStream(_Closed(), "test", SampleAssembler(4), 1.0, None, Link(system), recorded=True,
                          wanted=MESSAGES)
    got = []
    for data in datagrams:
        for msg in parse_datagram(ml.MAVLink(None), data):
            if stream.link.admit(msg, 0.0, ("10.0.0.2", 14550)) and msg.get_type() in MESSAGES:
                sample = stream.assembler.add(msg)
                if sample is not None:
                    got.append(plain(sample))
    return got, stream.summary()


def decoders() -> list:
    """The light decoder's plain loop, and its compiled frame scan where numba is installed."""
    out = [Decoder(MESSAGES)]
    compiled = Decoder(MESSAGES)
    if compiled.use_compiled():
        out.append(compiled)
    return out


def parsers() -> list:
    """(parse, lazy) of each way a datagram is parsed for `DatagramSource`: the decoders' `parse`, and the compiled
    scan's `parse_lazy` (an intact datagram handed over as its `Frames`, built only where asked for)."""
    out = [(d.parse, None) for d in decoders()]
    if len(out) > 1:
        out.append((out[-1][0], decoders()[-1].parse_lazy))
    return out


@pytest.mark.parametrize("seed,protocols", [(1, False), (2, False), (3, True)])
def test_the_fast_paths_assemble_what_the_per_message_path_assembles(seed, protocols):
    datagrams = link_datagrams(seed, protocols)
    want, want_summaries = fed_by_message(datagrams)
    for parse, lazy in parsers():
        got, summaries = fed_by_datagram(datagrams, parse, lazy=lazy)
        assert got == want
        assert summaries == want_summaries
    link = want_summaries.pop("link")
    assert link["undecodable"] > 0 and link["before_vehicle"] > 0
    counts = {k: sum(s[k] for s in want_summaries.values()) for k in ("lost", "duplicates", "out_of_order",
                                                                         "clock_restarts")}
    assert min(counts.values()) > 0, counts  # the damage was met
    assert sum(s["ignored"]["other_components"].get("154", 0) for s in want_summaries.values()) > 100  # the gimbal
    assert {system for system, _ in want} == {1, 2, 3} and len(want) > 700
    if protocols:  # signed frames and MAVLink 1 were met (unknown ids name no sender: not a vehicle's)
        firsts = {}
        for data in datagrams:
            sender = data[5] if data[0] == 0xFD else data[3]  # the first frame's system id, its marker and flags
            firsts.setdefault(sender, set()).add((data[0], data[2] if data[0] == 0xFD else 0))
        assert (0xFD, 1) in firsts[1] and (0xFE, 0) in firsts[3]


@pytest.mark.parametrize("system", [1, 3])
def test_one_vehicles_stream_assembles_what_its_per_message_path_assembles(system):
    datagrams = link_datagrams(4, protocols=True)
    want, want_summary = one_vehicle_by_message(datagrams, system)
    assert len(want) > 200 and want_summary["ignored"]["other_systems"] and want_summary["unknown"] > 10
    for parse, lazy in parsers():
        assert one_vehicle_by_datagram(datagrams, parse, system, lazy) == (want, want_summary)


def test_a_recorded_stream_is_not_timed_by_the_wall_clock(monkeypatch):
    """A recorded stream's datagrams are read as fast as this process goes: a stall of the process (a loaded
    machine) is no silence of the senders, and must not restart the link's sequence numbers."""
    import time

    datagrams = link_datagrams(2)
    want = fed_by_message(datagrams)
    clock = iter(range(0, 10**9, 2))  # two seconds pass between any two readings of the clock
    monkeypatch.setattr(time, "monotonic", lambda: float(next(clock)))
    for parse, lazy in parsers():
        assert fed_by_datagram(datagrams, parse, lazy=lazy) == want
        assert one_vehicle_by_datagram(datagrams, parse, 2, lazy) == one_vehicle_by_message(datagrams, 2)


def fed_with_clock(datagrams, compiled, systems="all"):
    """Every datagram through `Vehicles.feed_from` with an arrival time that jumps now and then (the links'
    resync) from one of two addresses: the samples and every count of the links."""
    vehicles = Vehicles(systems, SampleAssembler(4), compiled=compiled)
    rng, now, got, decoder = random.Random(11), 0.0, [], decoders()[-1]
    for data in datagrams:
        now += 2.5 if rng.random() < 0.01 else 0.004
        address = ("10.0.0.2", 14550) if rng.random() < 0.7 else ("10.0.0.3", 14551)
        messages = decoder.parse_lazy(data) if compiled else parse_datagram(decoder, data)
        i = 0
        while i < len(messages):
            i, out = vehicles.feed_from(messages, i, now, address, MESSAGES)
            if out is None:
                break
            got.append((out[0], plain(out[1])))
            i += 1
    links = {k: (dict(link.counts), dict(link.other_components), dict(link.addresses), link.vehicle_address)
             for k, link in vehicles.links.items()}
    return got, links, vehicles.summary(), dict(vehicles.counts)


def fleet_datagrams(n_vehicles: int, seed: int) -> list[bytes]:
    """`n_vehicles` vehicles, one datagram per vehicle and round, lost, repeated and reordered at random, and a
    stretch of 300 datagrams of vehicle 2 lost at once (a gap its 8-bit numbers wrap: measured on its clock)."""
    rng = random.Random(seed)
    rounds = list(mr.frame_rounds(fs.hover_frame(seed, duration=12.0), 4))  # 50 Hz
    timed = []
    for system in range(1, n_vehicles + 1):
        sender = ml.MAVLink(None, srcSystem=system, srcComponent=1)
        for k, (_, msgs) in enumerate(rounds):
            data = b"".join(mr.pack(m, sender) for m in msgs)
            if system == 2 and 200 <= k < 500 or rng.random() < 0.02:
                continue
            timed.append((k + system / (n_vehicles + 1), data))
            if rng.random() < 0.01:
                timed.append((k + 0.99, data))  # repeated a round later
    timed.sort(key=lambda x: x[0])
    return [d for _, d in timed]


@pytest.mark.skipif(not Decoder(MESSAGES).use_compiled(), reason="numba is not installed")
@pytest.mark.parametrize("case", ["damaged", "fleet", "given"])
def test_the_compiled_links_count_what_the_link_objects_count(case):
    """The links in arrays (one compiled call a datagram) against a `Link` object per vehicle: the same samples,
    counts, ignored components and systems and addresses, with the arrival time jumping (sequence numbers
    followed afresh), a gap longer than 255 packets, 20 vehicles (more than the first tracks) and given systems."""
    datagrams = link_datagrams(3, protocols=True) if case == "damaged" else fleet_datagrams(20, 4)
    systems = [2, 5, 7] if case == "given" else "all"
    want = fed_with_clock(datagrams, False, systems)
    assert fed_with_clock(datagrams, True, systems) == want
    counts = [links[0] for links in want[1].values()]
    assert sum(c.get("lost", 0) for c in counts) > 0 and sum(c.get("duplicates", 0) for c in counts) > 0
    if case == "fleet":
        assert len(want[1]) == 20 and want[1][2][0]["lost"] > 1000  # the gap: 300 rounds of 4 packets, measured on the vehicle's clock
    if case == "given":
        assert set(want[2]["other_systems"]) == {str(s) for s in range(1, 21)} - {"2", "5", "7"}
    if case == "damaged":
        assert want[3]["undecodable"] > 0 and any(links[1] for links in want[1].values())  # the gimbal


@pytest.mark.skipif(not Decoder(MESSAGES).use_compiled(), reason="numba is not installed")
def test_the_compiled_links_admit_one_message_as_the_objects_do():
    datagrams = link_datagrams(1)
    got = {}
    for compiled in (False, True):
        vehicles = Vehicles("all", SampleAssembler(4), compiled=compiled)
        got[compiled] = [(vehicles.admit(m, 0.0, None), vehicles.system) for d in datagrams[:400]
                         for m in parse_datagram(ml.MAVLink(None), d)]
    assert got[True] == got[False] and sum(a for a, _ in got[False]) > 800


def random_messages(rng, n_motors: int):
    """One vehicle's messages of every type the assembler reads, at random and damaged: time stamps ahead,
    repeated, behind (a little, and by a restarted clock), jumping and wrapping past 2**32 ms; zero stamps;
    NaN values; servo ports other than 0; voltages not sent; batteries other than id 0; HEARTBEATs of
    another component's kind (a gimbal, MAV_AUTOPILOT_INVALID) and with the armed flag on and off; landed
    states unknown; ESC telemetry; setpoints of a zero quaternion."""
    ms, usec, out = rng.choice([0, 5_000, 2**32 - 3_000]), rng.randrange(2**32), []
    first_type = 2 if n_motors == 4 else 13  # a quadrotor's, a hexarotor's HEARTBEAT
    out.append(ml.MAVLink_heartbeat_message(first_type, 3, 128 + 1, 0, 4, 3))
    for _ in range(900):
        step = rng.random()
        ms = (ms + (rng.choice([4, 5]) if step < 0.9 else rng.choice([0, -3, -2000, 1500, 5000]))) % 2**32
        usec = (usec + (rng.choice([4000, 5000]) if rng.random() < 0.95 else rng.choice([0, -1000]))) % 2**32
        kind = rng.random()
        nan = float("nan") if rng.random() < 0.02 else 0.0
        if kind < 0.35:
            angles = [rng.uniform(-3.2, 3.2) + nan for _ in range(3)]
            out.append(ml.MAVLink_attitude_message(ms if rng.random() > 0.01 else 0, *angles,
                                                   *(rng.gauss(0, 1) for _ in range(3))))
        elif kind < 0.6:
            servos = [rng.choice([0, 900, rng.randrange(1000, 2001), 2100]) for _ in range(16)]
            out.append(ml.MAVLink_servo_output_raw_message(usec if rng.random() > 0.02 else 0,
                                                           0 if rng.random() > 0.05 else 1, *servos))
        elif kind < 0.7:
            out.append(ml.MAVLink_sys_status_message(0, 0, 0, 0, rng.choice([0, 65535, 15000, 16800]), -1, -1,
                                                     0, 0, 0, 0, 0, 0, 0, 0, 0))
        elif kind < 0.74:
            cells = [rng.choice([65535, 4100, 3900]) for _ in range(10)]
            out.append(ml.MAVLink_battery_status_message(rng.choice([0, 0, 1]), 0, 0, 0, cells, -1, -1, -1, 50))
        elif kind < 0.78:
            out.append(ml.MAVLink_heartbeat_message(rng.choice([first_type, first_type, 26]), rng.choice([3, 3, 8]),
                                                    rng.choice([0, 128]), 0, 4, 3))
        elif kind < 0.82:
            out.append(ml.MAVLink_extended_sys_state_message(0, rng.choice([0, 1, 2])))
        elif kind < 0.88:
            rpm = [rng.randrange(0, 20000) for _ in range(4)]
            out.append(ml.MAVLink_esc_telemetry_1_to_4_message([0] * 4, [0] * 4, [0] * 4, [0] * 4, rpm, [0] * 4))
        else:
            q = [0.0] * 4 if rng.random() < 0.05 else [rng.gauss(0, 1) + nan for _ in range(4)]
            out.append(ml.MAVLink_attitude_target_message(ms if rng.random() > 0.05 else 0, 0, q, 0.0, 0.0, 0.0, 0.5))
    return out


def random_link(seed: int, n_motors: int) -> list[bytes]:
    """Three vehicles' `random_messages`, a few messages a datagram, interleaved."""
    rng = random.Random(seed)
    timed = []
    for system in (1, 2, 3):
        sender = ml.MAVLink(None, srcSystem=system, srcComponent=1)
        msgs = random_messages(rng, n_motors)
        k = 0
        while k < len(msgs):
            n = rng.randrange(1, 6)
            timed.append((k + 0.1 * system, b"".join(mr.pack(m, sender) for m in msgs[k:k + n])))
            k += n
    return [d for _, d in sorted(timed, key=lambda x: x[0])]


def assembled(datagrams, parse, prototype, compiled, lazy=None):
    """The samples (up to an error: its text) and every vehicle's summary and assembler answers."""
    vehicles = Vehicles("all", prototype, compiled=compiled)
    stream = SampleStream(_Closed(), "test", vehicles, 1.0, None, vehicles, recorded=True, wanted=MESSAGES)
    stream.source = DatagramSource(datagrams, parse, ('10.0.0.2', 14550), lazy)
    got, error = [], None
    try:
        for system, s in stream:
            got.append((system, plain(s)))
    except QuadfddError as exc:
        error = str(exc)
    answers = {k: (vehicle_stream(stream, k).summary(), dict(a.received), a.missing(), a.estimated, a.n_skipped)
               for k, a in vehicles.assemblers.items()}
    return got, error, answers, type(vehicles.assemblers.get(1)).__name__


@pytest.mark.skipif(not Decoder(MESSAGES).use_compiled(), reason="numba is not installed")
@pytest.mark.parametrize("seed,n_motors,options", [
    (5, 4, {}), (6, 4, {"needs_setpoint": True, "setpoint_wait_s": 0.5}), (7, 6, {"battery_voltage": 14}),
    (8, 4, {"pwm_range": (1100, 1900), "setpoint_hold_s": 0.02}), (9, 6, {"needs_setpoint": True, "setpoint_wait_s": 1e6}),
    (10, 4, {"link_motors": 6}),
])
def test_the_compiled_assembly_assembles_what_the_assemblers_assemble(seed, n_motors, options):
    """The assembly in arrays (read from the datagrams' bytes, or from messages decoded without them) against a
    `SampleAssembler` per vehicle, message for message: the same samples, counts, rates and what is missing,
    on every rule of the assembler met at random (`random_messages`), with the motor lag's own time constant."""
    from quadfdd.vehicle.motor import MotorLag

    options = dict(options)
    datagrams = random_link(seed, options.pop("link_motors", n_motors))
    motor = MotorLag(tau=0.03, k_omega=70.0)

    def prototype():
        return SampleAssembler(n_motors, motor_model=motor, **options)

    want = assembled(datagrams, decoders()[0].parse, prototype(), False)
    assert want[3] == "SampleAssembler"
    for parse, lazy in parsers():  # the plain loop's messages (their values), the compiled scan's (its bytes)
        got = assembled(datagrams, parse, prototype(), None, lazy)
        assert got[3] == "ArrayAssembler"
        assert got[:3] == want[:3]
    samples, error, answers = want[:3]
    if error and "has 6 motors" in error:  # a hexarotor refused (the case of 6 on the link, 4 in the model)
        assert not samples and seed == 10
        return
    counts = Counter()
    for summary, received, *_ in answers.values():
        counts.update({k: v for k, v in summary.items() if type(v) is int})
        counts.update({k: v for k, v in summary["withheld"].items()})
        counts.update(received)
    if options.get("setpoint_wait_s") == 0.5:  # stopped early: no setpoint in time
        assert error and "no attitude setpoint" in error and counts["no_setpoint_yet"] > 0
        return
    assert error is None and len(samples) > 100
    for key in ("out_of_order", "non_finite", "clock_restarts", "clock_wraps", "stale", "SYS_STATUS", "BATTERY_STATUS",
                "ESC_TELEMETRY_1_TO_4", "EXTENDED_SYS_STATE", "ATTITUDE_TARGET"):
        assert counts[key] > 0 or key == "ESC_TELEMETRY_1_TO_4" and n_motors > 4, (key, counts)
    if options.get("needs_setpoint"):
        assert counts["stale_setpoint"] + counts["no_setpoint_yet"] > 0
    with_setpoint = sum("psi_ref" in dict(s) for _, s in samples)
    assert 0 < with_setpoint < len(samples) or options.get("needs_setpoint") and with_setpoint == len(samples)
    assert len({dict(s)["battery_v"] for _, s in samples}) > 1  # measured and (where given) assumed


@pytest.mark.skipif(not Decoder(MESSAGES).use_compiled(), reason="numba is not installed")
def test_a_lazy_parse_gives_the_messages_of_the_parse():
    """`Decoder.parse_lazy`: an intact datagram as its `Frames` (the same messages by index, slice and iteration,
    with the same rows and bytes), any other as `parse` gives it."""
    decoder = decoders()[-1]
    lazy_ones = 0
    for data in link_datagrams(3, protocols=True):
        eager, lazy = decoder.parse(data), decoder.parse_lazy(data)
        if type(lazy).__name__ != "Frames":
            same = [(type(m), getattr(m, "data", m)) for m in lazy] == [(type(m), getattr(m, "data", m)) for m in eager]
            assert type(lazy) is type(eager) and same and eager.rows is None
            continue
        lazy_ones += 1
        assert len(lazy) == len(eager) and list(lazy) == eager and lazy[-1] == eager[-1]
        assert list(lazy[1:]) == eager[1:] and [lazy[i] for i in range(len(lazy))] == eager
        assert (lazy.rows == eager.rows).all() and (lazy[1:].rows == eager.rows[1:]).all()
        assert bytes(lazy.buf) == bytes(eager.buf) == data
    assert lazy_ones > 500
