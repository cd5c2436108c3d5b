"""A damaged link: each UDP datagram parsed afresh (junk costs only itself), lost counts that stay true
past 256 packets, STATUSTEXT only to the vehicle's own address, and the verdict qualified by what the
link lost by the same rule offline and live. The parser is driven with byte strings; the one test over
real sockets polls with generous timeouts and checks nothing that depends on delivery in time."""

from __future__ import annotations

import json
import socket
import struct
import time

import numpy as np
import pytest

import flight_sim as fs

pytest.importorskip("pyulog")
pytest.importorskip("pymavlink.mavutil")
from click.testing import CliRunner  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as ml  # noqa: E402

from mavlink_replay import replay  # noqa: E402
from quadfdd.cli import main  # noqa: E402
from quadfdd.mavlink import replay as mr  # noqa: E402
from quadfdd.mavlink.link import Link  # noqa: E402
from quadfdd.mavlink.notify import Notifier  # noqa: E402
from quadfdd.mavlink.receive import parse_datagram  # noqa: E402
from quadfdd.mavlink.stream import mavlink_samples  # noqa: E402

FAULT_AT = 12.0
JUNK = b"\xfd\xff\x00\x00\x00\x00"  # six bytes that start a packet claiming 255 bytes of payload


def flight_packets(seconds=20.0, seed=32, fault_at=FAULT_AT):
    """(log time, packet bytes) of a hovering flight as the product's sender packs it (system 1)."""
    frame = fs.hover_frame(seed, duration=seconds, fault_at=fault_at)
    sender = ml.MAVLink(None, srcSystem=1, srcComponent=1)
    return [(t, mr.pack(m, sender)) for t, msgs in mr.frame_rounds(frame, 4) for m in msgs]


def decoded(messages):
    return [m for m in messages if m.get_type() != "BAD_DATA"]


# ----------------------------------------------------------------------------- one datagram at a time
def test_a_junk_datagram_after_each_packet_costs_only_itself():
    packets = [p for _, p in flight_packets(5.0)]
    datagrams = [d for p in packets for d in (p, JUNK)]
    fresh = [parse_datagram(ml.MAVLink(None), d) for d in datagrams]
    assert len(decoded(m for ms in fresh for m in ms)) == len(packets)
    assert sum(len(ms) for ms in fresh[1::2]) == len(packets)  # each junk datagram: one BAD_DATA
    shared = ml.MAVLink(None)  # pymavlink's one parser across datagrams: what the attack exploits
    shared.robust_parsing = True
    sent = set(packets)
    kept = [m for d in datagrams for m in (shared.parse_buffer(d) or []) if bytes(m.get_msgbuf()) in sent]
    assert len(kept) < 0.1 * len(packets)


def test_inside_a_datagram_damage_costs_only_its_own_bytes():
    packets = [p for _, p in flight_packets(1.0)][:6]
    bad = bytearray(packets[1])
    bad[-1] ^= 0xFF  # fails its CRC
    datagram = b"noise\xfe" + packets[0] + bytes(bad) + packets[2] + b"\xfd\x01"  # junk, a good, a bad, a good, a cut
    got = parse_datagram(ml.MAVLink(None), datagram)
    kinds = [m.get_type() for m in got]
    assert kinds[0] == "BAD_DATA" and kinds[-1] == "BAD_DATA" and kinds.count("BAD_DATA") == 3
    assert [bytes(m.get_msgbuf()) for m in decoded(got)] == [packets[0], packets[2]]
    cut = parse_datagram(ml.MAVLink(None), packets[3][:-3])  # the rest of it in the next datagram is lost with it
    assert [m.get_type() for m in cut] == ["BAD_DATA"]
    assert decoded(parse_datagram(ml.MAVLink(None), packets[3][-3:] + packets[4]))[0].get_msgbuf() == packets[4]
    unknown_inside_junk = b"\x00\xfd\x00\x00\x00\x00\x01\x01\x11\x27\x00\xab\xcd"  # an unknown id, no CRC to check
    assert [m.get_type() for m in parse_datagram(ml.MAVLink(None), unknown_inside_junk)] == ["BAD_DATA"]


# ----------------------------------------------------------------------------- lost counts
def test_a_gap_wider_than_the_sequence_numbers_is_counted_on_the_autopilot_clock():
    packets = [p for _, p in flight_packets(20.0)]
    gone = set(range(2000, 2600)) | set(range(3100, 3103))  # 600 in a row (wraps the 8-bit numbers), then 3
    link = Link()
    parser = ml.MAVLink(None)
    for i, p in enumerate(packets):
        if i not in gone:
            for m in parse_datagram(parser, p):
                link.admit(m)
    assert link.counts["lost"] == len(gone) and link.counts["packets"] == len(packets) - len(gone)


def test_after_a_silence_the_lost_packets_are_measured_on_the_autopilot_clock():
    packets = [p for _, p in flight_packets(20.0)]
    link, parser, now = Link(), ml.MAVLink(None), 0.0
    for i, p in enumerate(packets):
        if 1500 <= i < 2100:
            continue  # the link is down for 3 s: the sequence numbers are followed afresh after it
        now += 0.005 if i != 2100 else 3.0
        for m in parse_datagram(parser, p):
            link.admit(m, now)
    assert abs(link.counts["lost"] - 600) <= 8  # the interval of ATTITUDE around it holds a few packets


# ----------------------------------------------------------------------------- the ground station
def test_statustext_goes_to_the_vehicle_address_not_to_the_last_sender():
    """The vehicle (valid packets) and a stranger (junk, and valid packets of another system id) send to
    live; STATUSTEXT goes to the vehicle's address only."""
    stream = mavlink_samples("udpin:127.0.0.1:0", timeout=30.0)
    port = stream.source.sock.getsockname()[1]
    vehicle, stranger = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    stream.__enter__()  # the connection stays open after the iteration, to send on
    try:
        for s in (vehicle, stranger):
            s.bind(("127.0.0.1", 0))
            s.settimeout(60.0)
        packets = [p for _, p in flight_packets(2.0)]
        other = ml.MAVLink(None, srcSystem=9, srcComponent=1)
        for p in packets[:200]:
            vehicle.sendto(p, ("127.0.0.1", port))
            stranger.sendto(JUNK, ("127.0.0.1", port))
        stranger.sendto(mr.pack(ml.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3), other), ("127.0.0.1", port))
        deadline = time.monotonic() + 60.0
        for _ in stream:
            if stream.link.counts["packets"] >= 150 or time.monotonic() > deadline:
                break
        assert stream.link.vehicle_address == vehicle.getsockname()
        notifier = Notifier(stream.conn, send=stream.send_to_vehicle)
        notifier.notify({"kind": "verdict", "t": 1.0, "message": "fault", "component_names": ["motor 1"]}, system=1)
        got = ml.MAVLink(None).parse_buffer(vehicle.recv(2048))
        assert got[0].get_type() == "STATUSTEXT" and got[0].text == "FDD: motor 1 fault"
        stranger.setblocking(False)
        with pytest.raises(BlockingIOError):
            stranger.recv(2048)
    finally:
        stream.close()
        vehicle.close()
        stranger.close()


def test_nothing_is_sent_before_a_valid_packet_of_the_vehicle():
    class Conn:
        mav = ml.MAVLink(None, srcSystem=1, srcComponent=191)

        def write(self, buf):  # pragma: no cover - the stream never writes without an address
            raise AssertionError("sent without an address")

    notifier = Notifier(Conn(), send=lambda buf: False)
    notifier.notify({"kind": "verdict", "t": 1.0, "message": "fault"}, system=1)
    notifier.notify({"kind": "alarm", "t": 3.0, "stage": "detection"}, system=1)
    notifier.close(1)
    assert notifier.summary()["sent"] == 0 and notifier.summary()["unsent"] == 1


# ----------------------------------------------------------------------------- the verdict, qualified
@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    d = tmp_path_factory.mktemp("link_model")
    healthy = fs.write_hover_ulog(d / "healthy.ulg", 31, duration=40.0)
    out = CliRunner().invoke(main, ["log", str(healthy), "--train", str(healthy), "--save", str(d / "m.zip")])
    assert out.exit_code == 0, out.output
    return d / "m.zip"


def damaged(share, seed=1, junk=False):
    """The faulty flight's packets with `share` of them failing their CRC; with `junk`, a junk datagram
    after each packet."""
    rng = np.random.default_rng(seed)
    out = []
    for t, p in flight_packets():
        p = bytearray(p)
        if rng.random() < share:
            p[-2] ^= 0x5A
        out.append((t, bytes(p)))
        if junk:
            out.append((t, JUNK))
    return out


@pytest.mark.parametrize("share", [0.0, 0.1, 0.3, 0.5])
def test_the_same_losses_give_the_same_qualification_offline_and_live(model_path, tmp_path, monkeypatch, share):
    items = damaged(share)
    tlog = tmp_path / "damaged.tlog"
    tlog.write_bytes(b"".join(struct.pack(">Q", int(round(t * 1e6))) + p for t, p in items))
    offline = CliRunner().invoke(main, ["log", str(tlog), "--model", str(model_path), "--json"])
    assert offline.exit_code == 0, offline.output
    off = json.loads(offline.stdout)["logs"][0]
    replay(monkeypatch, [p for _, p in items])
    live = CliRunner().invoke(main, ["live", "udpin:127.0.0.1:14550", "--model", str(model_path), "--timeout", "0.2",
                                     "--json"])
    assert live.exit_code == 0, live.output
    on = json.loads(live.stdout.splitlines()[-1])
    assert on["status"] == off["status"], (on["reason"], off["reason"])
    for verdict in (on, off):  # most of the flight not measured: the verdict says so, offline and live alike
        assert ("were repaired" in verdict["reason"]) == (share >= 0.3), verdict["reason"]
    if share <= 0.3:  # beyond, both are inconclusive; live's median intervals then grow with the loss
        assert abs(on["repaired_share"] - off["repaired_share"]) < 0.2
    if share == 0.0:
        assert on["status"] == "fault" and on["components"] == [1] and on["repaired_share"] == 0.0


def test_junk_after_each_packet_leaves_the_clean_verdict(model_path, monkeypatch):
    replay(monkeypatch, [p for _, p in damaged(0.0, junk=True)])
    out = CliRunner().invoke(main, ["live", "udpin:127.0.0.1:14550", "--model", str(model_path), "--timeout", "0.2",
                                    "--json"])
    summary = json.loads(out.stdout.splitlines()[-1])
    st = summary["stream"]
    assert st["lost"] == 0 and st["undecodable"] == len(flight_packets())
    assert summary["status"] == "fault" and summary["components"] == [1] and summary["repaired_share"] == 0.0
