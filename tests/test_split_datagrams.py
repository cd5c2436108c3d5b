"""Frames cut across datagrams (a serial-to-UDP bridge forwarding a byte stream in datagrams of any size) decode
as the same stream in whole frames: the same messages as pymavlink's parser fed the byte stream, and the same
samples and counts as one datagram per vehicle and round; a cut tail that no datagram completes (junk that claims
a frame) counts as each datagram parsed alone does (`quadfdd.mavlink.tails`)."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

import flight_sim as fs

pytest.importorskip("pymavlink.mavutil")
from pymavlink.dialects.v20 import ardupilotmega as ml  # noqa: E402

from quadfdd.mavlink import replay as mr  # noqa: E402
from quadfdd.mavlink.tails import MAX_FRAME, CutTails  # noqa: E402
from quadfdd.mavlink.wire import BadData  # noqa: E402
from test_stream_paths import decoders, fed_by_datagram, fed_by_message, link_datagrams  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


def vehicles_datagrams(seconds: float = 1.5, signed: bool = True) -> list[bytes]:
    """Three vehicles, one whole-frame datagram per vehicle and round (system 2 signs its frames)."""
    rounds = list(mr.frame_rounds(fs.hover_frame(4, duration=seconds + 0.5), 4))
    rounds = [(t, msgs) for t, msgs in rounds if t - rounds[0][0] <= seconds]
    out = []
    for system in (1, 2, 3):
        sender = ml.MAVLink(None, srcSystem=system, srcComponent=1)
        if signed and system == 2:
            sender.signing.secret_key, sender.signing.sign_outgoing = bytes(range(32)), True
        out += [(t + 0.001 * system, b"".join(mr.pack(m, sender) for m in msgs)) for t, msgs in rounds]
    return [d for _, d in sorted(out)]


def cut(stream: bytes, sizes) -> list[bytes]:
    """`stream` cut into datagrams of the sizes given in turn."""
    out, i, sizes = [], 0, list(sizes)
    while i < len(stream):
        size = sizes[len(out) % len(sizes)]
        out.append(stream[i:i + size])
        i += size
    return out


def headers(messages) -> list:
    return [(m.get_type(), m.get_srcSystem(), m.get_seq(), bytes(m.get_msgbuf())) for m in messages]


def test_a_stream_cut_at_every_size_decodes_as_pymavlinks_parser_reads_it():
    whole = vehicles_datagrams(0.25)
    stream = b"".join(whole)
    want = headers(ml.MAVLink(None).parse_buffer(stream))  # pymavlink's parser, fed the byte stream
    assert len(want) > 150 and any(m[1] == 2 and len(m[3]) > 13 + 12 + 28 for m in want)  # signed frames met
    for decoder in decoders():
        tails = CutTails(decoder.parse)
        assert headers(m for d in whole for m in tails.messages(d)) == want
        for size in range(1, MAX_FRAME + 21):
            tails = CutTails(decoder.parse)
            got = [m for d in cut(stream, [size]) for m in tails.messages(d, ("10.0.0.3", 14550))]
            assert headers(got) == want, size
            assert not tails.held


def test_a_split_stream_assembles_the_samples_and_counts_of_whole_frames():
    whole = vehicles_datagrams()
    want = fed_by_datagram(whole, decoders()[0].parse)
    assert len(want[0]) > 200 and set(want[1]) == {1, 2, 3, "link"}
    stream = b"".join(whole)
    rng = random.Random(5)
    for sizes in ([1], [100], [279], [280], [281], [7, 300, 64], [rng.randrange(1, 400) for _ in range(50)]):
        for decoder in decoders():
            assert fed_by_datagram(cut(stream, sizes), decoder.parse) == want, sizes


def test_tails_no_datagram_completes_count_as_each_datagram_alone():
    """Junk that claims a frame at a datagram's end (a 6-byte datagram starting with a marker after each one, a
    frame cut short), and the damage of `link_datagrams`: what each datagram parsed alone gives."""
    rng = random.Random(7)
    datagrams = []
    for data in link_datagrams(3, protocols=True):
        datagrams.append(data)
        if rng.random() < 0.2:
            datagrams.append(bytes([0xFD, 200]) + bytes(rng.getrandbits(8) for _ in range(4)))
        if rng.random() < 0.1:
            datagrams[-1] = datagrams[-1][:-rng.randrange(1, 12)]  # its last frame cut short, never completed
    datagrams.append(bytes([0xFE, 30, 1, 2]))  # the last datagram's tail: handed over at the end
    want = fed_by_message(datagrams)
    assert want[1]["link"]["undecodable"] > 100
    for decoder in decoders():
        assert fed_by_datagram(datagrams, decoder.parse) == want


def test_each_sender_has_its_own_tail():
    """Two bridges cutting their own streams at different sizes, their datagrams interleaved: each sender's
    messages are its stream's."""
    a, b = (b"".join(d for d in vehicles_datagrams(0.6, signed=False) if d[5] == system) for system in (1, 3))
    want = {"a": headers(ml.MAVLink(None).parse_buffer(a)), "b": headers(ml.MAVLink(None).parse_buffer(b))}
    streams = {"a": cut(a, [33]), "b": cut(b, [57, 5])}
    turns = ["a"] * len(streams["a"]) + ["b"] * len(streams["b"])
    random.Random(2).shuffle(turns)  # each sender's datagrams in its own order, the two interleaved at random
    tails, got, taken = CutTails(decoders()[-1].parse), {"a": [], "b": []}, {"a": 0, "b": 0}
    for name in turns:
        got[name] += tails.messages(streams[name][taken[name]], name)
        taken[name] += 1
    for name in "ab":
        assert headers(got[name]) == want[name] and len(want[name]) > 100
        assert not any(type(m) is BadData for m in got[name])


@pytest.mark.skipif(not (SHARED / "ardupilot_cutprop" / "hover_good_prop_2.BIN").is_file(),
                    reason="no shared ArduPilot log (../shared/data)")
def test_a_replayed_log_in_100_byte_datagrams_is_the_whole_stream(tmp_path):
    from quadfdd.logs.read import read_log
    from quadfdd.mavlink.receive import decoder, recorded_messages
    from quadfdd.mavlink.roles import MESSAGES

    path = tmp_path / "x.tlog"
    mr.write_tlog(mr.flight_rounds(read_log(SHARED / "ardupilot_cutprop" / "hover_good_prop_2.BIN")), path)
    whole = [m.get_msgbuf() for m, _ in recorded_messages(path, decoder(MESSAGES))]
    want = fed_by_datagram(whole, decoders()[0].parse)
    assert want[1][1]["packets"] > 5000 and want[1][1]["lost"] == 0
    for decoder_ in decoders():
        assert fed_by_datagram(cut(b"".join(whole), [100]), decoder_.parse) == want


def test_a_socket_receives_a_split_stream_whole():
    """Over a real socket (the reader thread's own carry): a vehicle's stream cut in 100-byte datagrams gives
    every packet and sample, none lost or undecodable. Polls with a generous deadline; loopback delivers."""
    import socket
    import time

    from quadfdd.mavlink.stream import mavlink_samples

    stream = mavlink_samples("udpin:127.0.0.1:0", timeout=30.0)
    port = stream.source.sock.getsockname()[1]
    whole = [d for d in vehicles_datagrams(1.0, signed=False) if d[5] == 1]
    sent = sum(len(ml.MAVLink(None).parse_buffer(d)) for d in whole)
    bridge = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stream.__enter__()
    try:
        for data in cut(b"".join(whole), [100]):
            bridge.sendto(data, ("127.0.0.1", port))
        deadline, samples = time.monotonic() + 60.0, 0
        for _ in stream:
            samples += 1
            if stream.link.counts["packets"] >= sent or time.monotonic() > deadline:
                break
        summary = stream.summary()
    finally:
        stream.close()
        bridge.close()
    assert summary["packets"] == sent and summary["lost"] == 0 and summary["undecodable"] == 0
    assert samples == len(whole) > 40
