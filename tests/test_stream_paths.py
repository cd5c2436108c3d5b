"""The live stream's fast paths give what its per-message path gives: a link's datagrams (several vehicles,
a gimbal, packets lost, repeated, reordered, bit flips, junk, a restarted clock), parsed by the light
decoder (its plain loop and its compiled frame scan) and handed over a datagram at a time
(`SampleStream`, `Vehicles.feed`), assemble the same samples, sample for sample, with the same counts as
pymavlink's decoding of each datagram fed one message at a time through `Vehicles.admit` and `add`."""

from __future__ import annotations

import math
import random

import pytest

import flight_sim as fs

pytest.importorskip("pymavlink.mavutil")
from pymavlink.dialects.v20 import ardupilotmega as ml  # noqa: E402

from quadfdd.mavlink import replay as mr  # noqa: E402
from quadfdd.mavlink.receive import DatagramSource, SampleStream, parse_datagram  # noqa: E402
from quadfdd.mavlink.roles import MESSAGES  # noqa: E402
from quadfdd.mavlink.stream import SampleAssembler  # noqa: E402
from quadfdd.mavlink.vehicles import Vehicles, vehicle_stream  # noqa: E402
from quadfdd.mavlink.wire import Decoder  # noqa: E402


class _Closed:
    def close(self):
        pass


def link_datagrams(seed: int) -> list[bytes]:
    """Three vehicles and a gimbal (system 2's component 154) on one link, one datagram per vehicle and
    round, damaged at random; system 1's clock restarts halfway."""
    rng = random.Random(seed)
    frame = fs.hover_frame(4, duration=6.0, fault_at=3.0)
    rounds = list(mr.frame_rounds(frame, 4))
    restarted = list(mr.frame_rounds(frame.assign(t=frame["t"] - frame["t"].iloc[0] + 0.02), 4))
    timed = []
    for system, component in ((1, 1), (2, 1), (3, 1), (2, 154)):
        sender = ml.MAVLink(None, srcSystem=system, srcComponent=component)
        flight = rounds + restarted[:100] if system == 1 else rounds
        for k, (_, msgs) in enumerate(flight):
            if component != 1:  # a gimbal: its own ATTITUDE, no autopilot's HEARTBEAT
                msgs = [m for m in msgs if m.get_type() != "HEARTBEAT"]
            timed.append((k + 0.1 * system + 0.01 * component, [mr.pack(m, sender) for m in msgs]))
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


def fed_by_datagram(datagrams, parse):
    """(system, sample) of the live path, and the vehicles' summaries."""
    vehicles = Vehicles("all", SampleAssembler(4))
    stream = SampleStream(_Closed(), "test", vehicles, 1.0, None, vehicles, recorded=True, wanted=MESSAGES)
    stream.source = DatagramSource(datagrams, parse, ('10.0.0.2', 14550))
    got = [(system, plain(s)) for system, s in stream]
    return got, {k: vehicle_stream(stream, k).summary() for k in vehicles.links}


def fed_by_message(datagrams):
    """The same, decoded by pymavlink and fed one message at a time through `admit` and `add`."""
    vehicles = Vehicles("all", SampleAssembler(4))
    stream = SampleStream(_Closed(), "test", vehicles, 1.0, None, vehicles, recorded=True, wanted=MESSAGES)
    got = []
    for data in datagrams:
        for msg in parse_datagram(ml.MAVLink(None), data):
            if vehicles.admit(msg, 0.0, ("10.0.0.2", 14550)) and msg.get_type() in MESSAGES:
                out = vehicles.add(msg)
                if out is not None:
                    got.append((out[0], plain(out[1])))
    return got, {k: vehicle_stream(stream, k).summary() for k in vehicles.links}


@pytest.mark.parametrize("seed", [1, 2])
def test_the_fast_paths_assemble_what_the_per_message_path_assembles(seed):
    datagrams = link_datagrams(seed)
    want, want_summaries = fed_by_message(datagrams)
    decoders = [Decoder(MESSAGES)]
    compiled = Decoder(MESSAGES)
    if compiled.use_compiled():
        decoders.append(compiled)
    for decoder in decoders:
        got, summaries = fed_by_datagram(datagrams, decoder.parse)
        assert got == want
        assert summaries == want_summaries
    counts = {k: sum(s[k] for s in want_summaries.values()) for k in ("lost", "duplicates", "out_of_order",
                                                                         "clock_restarts")}
    assert min(counts.values()) > 0, counts  # the damage was met
    assert sum(s["ignored"]["other_components"].get("154", 0) for s in want_summaries.values()) > 100  # the gimbal
    assert {system for system, _ in want} == {1, 2, 3} and len(want) > 700
