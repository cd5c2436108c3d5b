"""The light MAVLink decoder against pymavlink, its reference: the same CRC, the same messages and field
values for every message of the dialect (MAVLink 1, 2 and signed frames), the same parse of streams with
junk and bit flips, the same messages from a recorded stream (`quadfdd replay`'s .tlog, and the shared
.tlogs when present) and the same samples on the live path."""

from __future__ import annotations

import math
import random
import struct
from pathlib import Path

import pytest

import flight_sim as fs

pytest.importorskip("pymavlink.mavutil")
from pymavlink.dialects.v20 import ardupilotmega as ml  # noqa: E402
from pymavlink.generator.mavcrc import x25crc_slow  # noqa: E402

from quadfdd.mavlink import replay as mr  # noqa: E402
from quadfdd.mavlink.receive import MessageSource, decoder, parse_datagram, recorded_messages  # noqa: E402
from quadfdd.mavlink.roles import MESSAGES  # noqa: E402
from quadfdd.mavlink.stream import mavlink_samples  # noqa: E402
from quadfdd.mavlink.wire import Decoder, crc_mcrf4xx, parse_frames  # noqa: E402

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def same_value(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same_value(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


def same_message(light, ref) -> bool:
    """The same type, header, frame bytes and (decoded) fields as pymavlink's message."""
    if light.get_type() != ref.get_type():
        return False
    if light.get_type() == "BAD_DATA":
        return bytes(light.data) == bytes(ref.data)
    header = ("get_msgId", "get_seq", "get_srcSystem", "get_srcComponent", "get_crc")
    if any(getattr(light, h)() != getattr(ref, h)() for h in header) or light.get_msgbuf() != bytes(ref.get_msgbuf()):
        return False
    if light.get_type().startswith("UNKNOWN"):
        return True
    fields = light.to_dict()
    ref_fields = {k: v for k, v in ref.to_dict().items() if k != "mavpackettype"}
    return fields.keys() == ref_fields.keys() and all(same_value(fields[k], ref_fields[k]) for k in fields)


def random_frames(rng, *, version, signed=False, system=7):
    """One frame of every message of the dialect, its payload random bytes, packed by pymavlink."""
    sender = ml.MAVLink(None, srcSystem=system, srcComponent=1)
    if signed:
        sender.signing.secret_key = bytes(range(32))
        sender.signing.sign_outgoing = True
    out = []
    for msgid, cls in sorted(ml.mavlink_map.items()):
        if version == 1 and msgid > 255:
            continue
        payload = bytes(rng.getrandbits(8) for _ in range(cls.unpacker.size))
        if rng.random() < 0.3:  # trailing zeros: MAVLink 2 truncates them
            cut = rng.randrange(cls.unpacker.size)
            payload = payload[:cut] + bytes(cls.unpacker.size - cut)
        msg = cls.__new__(cls)
        ml.MAVLink_message.__init__(msg, msgid, cls.msgname)
        out.append(msg._pack(sender, cls.crc_extra, payload, force_mavlink1=version == 1))
        sender.seq = (sender.seq + 1) % 256
    return out


def test_the_crc_is_mcrf4xx():
    rng = random.Random(1)
    for n in (0, 1, 2, 9, 40, 255, 280):
        data = bytes(rng.getrandbits(8) for _ in range(n))
        assert crc_mcrf4xx(data) == x25crc_slow(data).crc
        assert crc_mcrf4xx(data[n // 2:], crc_mcrf4xx(data[:n // 2])) == x25crc_slow(data).crc
    assert crc_mcrf4xx(b"123456789") == 0x6F91  # the catalogue's check value of CRC-16/MCRF4XX


@pytest.mark.parametrize("version,signed", [(1, False), (2, False), (2, True)])
def test_every_message_of_the_dialect_decodes_as_pymavlink_decodes_it(version, signed):
    frames = random_frames(random.Random(version + 10 * signed), version=version, signed=signed)
    light, ref = Decoder(), ml.MAVLink(None)
    assert len(frames) > 150
    for frame in frames:
        got, want = light.decode(frame), ref.decode(bytearray(frame))
        assert got is not None and same_message(got, want), want.get_type()
    broken = bytearray(frames[0])
    broken[len(broken) - 2 - 13 * signed] ^= 0x10  # a flipped bit fails the CRC
    assert light.decode(bytes(broken)) is None
    assert light.decode(frames[0][:-1]) is None  # a frame shorter than its header says


def test_only_the_messages_asked_for_are_unpacked():
    frames = random_frames(random.Random(3), version=2)
    light = Decoder(fields=MESSAGES)
    got = [light.decode(f) for f in frames]
    assert {m.get_type() for m in got if m.to_dict()} == set(MESSAGES)
    assert all(m.get_crc() is not None for m in got)  # every known message's CRC is checked still


def damaged_stream(rng, frames, n_datagrams=300):
    """Datagrams of a few frames each, with junk between them and random bit flips."""
    out = []
    for _ in range(n_datagrams):
        parts = []
        for _ in range(rng.randrange(1, 6)):
            parts.append(rng.choice(frames))
            if rng.random() < 0.3:
                junk = bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 30)))
                parts.append(rng.choice([b"\xfd", b"\xfe", b""]) + junk)
        data = bytearray(b"".join(parts))
        for _ in range(rng.choice([0, 0, 1, 3])):
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        out.append(bytes(data[:rng.randrange(len(data) // 2, len(data) + 1)] if rng.random() < 0.1 else data))
    return out


def light_decoders(fields=None):
    """The light decoder with its plain loop, and with the compiled frame scan where numba is installed."""
    plain, compiled = Decoder(fields), Decoder(fields)
    return [plain, compiled] if compiled.use_compiled() else [plain]


@pytest.mark.parametrize("compiled", [False, True], ids=["plain loop", "compiled scan"])
def test_damaged_datagrams_parse_as_with_pymavlink(compiled):
    rng = random.Random(5)
    frames = random_frames(rng, version=1) + random_frames(rng, version=2) + random_frames(rng, version=2, signed=True)
    frames.append(b"\xfd\x00\x00\x00\x07\x05\x01\x99\x99\x00\xab\xcd")  # an id the dialect does not know
    decoders = light_decoders()
    if compiled and len(decoders) < 2:
        pytest.skip("numba is not installed: no compiled frame scan")
    light, kinds = decoders[-1 if compiled else 0], set()
    for data in damaged_stream(rng, frames):
        got, want = parse_datagram(light, data), parse_datagram(ml.MAVLink(None), data)
        assert len(got) == len(want) and all(same_message(g, w) for g, w in zip(got, want))
        kinds.update(m.get_type().split("_")[0] for m in got)
    assert {"BAD", "UNKNOWN"} <= kinds and len(kinds) > 20  # junk, unknown ids and many messages were met


def test_the_one_loop_parse_of_a_datagram_is_parse_frames():
    """`Decoder.parse` decodes the packets at a datagram's start in its own loop (or finds them by the compiled
    scan) and hands the rest to `parse_frames`: the same messages as `parse_frames` alone, on clean, damaged and
    truncated datagrams."""
    rng = random.Random(8)
    frames = random_frames(rng, version=1) + random_frames(rng, version=2) + random_frames(rng, version=2, signed=True)
    frames.append(b"\xfd\x00\x00\x00\x07\x05\x01\x99\x99\x00\xab\xcd")  # an id the dialect does not know
    clean = [b"".join(rng.choice(frames) for _ in range(rng.randrange(1, 6))) for _ in range(100)]
    fast_paths = 0
    for light in light_decoders() + light_decoders(MESSAGES):
        for data in clean + damaged_stream(rng, frames):
            got, want = light.parse(data), parse_frames(data, light.decode)
            assert len(got) == len(want) and all(same_message(g, w) for g, w in zip(got, want))
            fast_paths += bool(got) and got[0].get_type() != "BAD_DATA"
    assert fast_paths > 200 * len(light_decoders())


def pymavlink_recorded(path):
    conn = ml_connection(path)
    source = MessageSource(conn, recorded=True)  # no path: pymavlink's reader
    out = []
    while (got := source.next(0.1)) is not None:
        out.append(got[0])
    conn.close()
    return out


def ml_connection(path):
    from pymavlink import mavutil

    return mavutil.mavlogfile(str(path))


def replay_tlog(tmp_path):
    frame = fs.hover_frame(4, duration=6.0, fault_at=3.0)
    path = tmp_path / "replay.tlog"
    mr.write_tlog(mr.frame_rounds(frame, 4), path)
    return path


def test_a_recorded_stream_reads_as_with_pymavlink(tmp_path):
    path = replay_tlog(tmp_path)
    got = [m for m, _ in recorded_messages(path, decoder())]
    want = pymavlink_recorded(path)
    assert len(got) == len(want) > 1000 and all(same_message(g, w) for g, w in zip(got, want))


def test_the_live_path_assembles_the_same_samples_as_with_pymavlink(tmp_path, monkeypatch):
    path = replay_tlog(tmp_path)
    light = list(mavlink_samples(str(path), n_motors=4))
    import quadfdd.mavlink.receive as receive

    monkeypatch.setattr(receive, "recorded_messages", lambda path, decoder: None)  # pymavlink's reader instead
    ref = list(mavlink_samples(str(path), n_motors=4))
    assert len(light) == len(ref) > 250
    assert all(a.keys() == b.keys() and all(same_value(a[k], b[k]) for k in a) for a, b in zip(light, ref))


def test_a_damaged_recorded_stream_keeps_every_intact_packet(tmp_path):
    path = replay_tlog(tmp_path)
    data = bytearray(path.read_bytes())
    rng = random.Random(9)
    for _ in range(40):
        data[rng.randrange(len(data))] ^= 0xFF
    data[5000:5000] = b"\xfd\x30junk that is no packet"
    damaged = tmp_path / "damaged.tlog"
    damaged.write_bytes(bytes(data))
    clean = [m.get_msgbuf() for m, _ in recorded_messages(path, decoder())]
    got = [m for m, _ in recorded_messages(damaged, decoder())]
    good = [m for m in got if m.get_type() != "BAD_DATA"]
    assert all(m.get_msgbuf() in set(clean) for m in good if not m.get_type().startswith("UNKNOWN"))
    assert len(clean) - 45 <= len(good) < len(clean)  # a flip costs its own packet (and rarely a neighbour)
    assert 0 < sum(m.get_type() == "BAD_DATA" for m in got) <= 41


def shared_tlogs():
    return sorted(SHARED.rglob("*.tlog")) if SHARED.is_dir() else []


@pytest.mark.skipif(not shared_tlogs(), reason="no .tlog in the shared data (../shared/data)")
@pytest.mark.parametrize("path", shared_tlogs(), ids=lambda p: p.name)
def test_the_shared_tlogs_read_as_with_pymavlink(path):
    got = [m for m, _ in recorded_messages(path, decoder())]
    want = pymavlink_recorded(path)
    good = [m for m in got if m.get_type() != "BAD_DATA"]
    assert [m.get_msgbuf() for m in good] == [bytes(m.get_msgbuf()) for m in want if m.get_type() != "BAD_DATA"]
    assert all(same_message(g, w) for g, w in zip(good, [m for m in want if m.get_type() != "BAD_DATA"]))


def test_signed_frames_carry_their_signature_and_are_not_checked():
    sender = ml.MAVLink(None, srcSystem=3, srcComponent=1)
    sender.signing.secret_key, sender.signing.sign_outgoing = bytes(32), True
    frame = mr.pack(ml.MAVLink_attitude_message(10, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0), sender)
    assert frame[2] & 1 and len(frame) == 10 + frame[1] + 2 + 13
    msg = decoder(MESSAGES).decode(frame)
    assert msg.get_type() == "ATTITUDE" and msg.time_boot_ms == 10 and abs(msg.roll - 0.1) < 1e-7
    wrong_signature = frame[:-1] + bytes([frame[-1] ^ 1])  # as pymavlink without a key: accepted
    assert decoder(MESSAGES).decode(wrong_signature) is not None
    assert struct.unpack_from("<H", frame, 10 + frame[1])[0] == msg.get_crc()


def test_the_assemblers_plain_number_conversions_equal_the_array_path():
    """The stream converts one message at a time with plain floats: the same as the arrays offline."""
    import numpy as np

    from quadfdd.logs.conversions import nearest_turn, quaternion_to_euler

    rng = np.random.default_rng(2)
    q = rng.normal(size=(2000, 4)) * rng.choice([1e-3, 1.0, 100.0], size=(2000, 1))
    q[::7, 2] = 0.0
    arrays = np.column_stack(quaternion_to_euler(q))
    plain = np.array([quaternion_to_euler([float(v) for v in row]) for row in q])
    assert np.allclose(plain, arrays, rtol=0, atol=4e-16 * np.pi)  # libm beside numpy's arctan2: a bit or two
    assert isinstance(quaternion_to_euler([1.0, 0.0, 0.0, 0.0])[0], float)
    angle, ref = rng.normal(size=2000) * 10, rng.normal(size=2000) * 30
    assert [nearest_turn(float(a), float(r)) for a, r in zip(angle, ref)] == nearest_turn(angle, ref).tolist()
    from quadfdd.vehicle.motor import MotorLag

    lag = MotorLag()
    for _ in range(200):
        w, v, dt = (rng.random(4) * 900).tolist(), (rng.random(4) * 16).tolist(), float(rng.random() * 0.01)
        assert lag.step(w, v, dt) == lag.step(np.array(w), np.array(v), dt).tolist()  # bit for bit
    from quadfdd.logs.conversions import pwm_to_unit

    pwm = rng.integers(0, 2600, size=(500, 8))
    for lo, hi in ((1000.0, 2000.0), (1100, 1900)):
        got = [pwm_to_unit(tuple(row.tolist()), lo, hi) for row in pwm]  # one message's channels
        assert got == pwm_to_unit(pwm, lo, hi).tolist()  # bit for bit
        assert got[0] == [pwm_to_unit(int(p), lo, hi) for p in pwm[0]]
