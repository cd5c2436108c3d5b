"""A MAVLink connection that replays packed messages through pymavlink's parser, for tests that must
not depend on UDP delivery or the machine's load (the wire format is still exercised). The packets are
packed by the product's sender (`quadfdd.mavlink.replay.pack`: sequence numbers as on a link)."""

from __future__ import annotations

from collections import deque

from quadfdd.mavlink.receive import parse_datagram
from quadfdd.mavlink.replay import pack


class ReplayConnection:
    """What `pymavlink.mavutil.mavlink_connection` returns, reduced to what the stream reader uses.

    Parameters
    ----------
    messages : iterable of MAVLink messages, of (system, component, message) or of bytes
        Messages are packed (sequence numbers counting up per sender; system 1, component 1 unless
        given) and parsed back; bytes (a damaged or repeated datagram) go to the parser as they are.
    """

    def __init__(self, messages):
        from pymavlink.dialects.v20 import ardupilotmega as ml

        senders = {}
        parser = ml.MAVLink(None)
        self.queue = deque()
        self.written = []
        self.mav = ml.MAVLink(self, srcSystem=255, srcComponent=0)  # what `--notify` sends through
        for m in messages:
            if isinstance(m, (bytes, bytearray)):
                data = bytes(m)
            else:
                key, m = (m[:2], m[2]) if isinstance(m, tuple) else ((1, 1), m)
                sender = senders.setdefault(key, ml.MAVLink(None, srcSystem=key[0], srcComponent=key[1]))
                data = pack(m, sender)
            self.queue.extend(parse_datagram(parser, data))  # each datagram parsed afresh, as over UDP
        self.closed = False

    def recv_match(self, type=None, blocking=False, timeout=None):  # noqa: A002 - pymavlink's name
        while self.queue:
            msg = self.queue.popleft()
            if type is None or msg.get_type() in type:
                return msg
        return None

    def write(self, buf):
        self.written.append(bytes(buf))

    def close(self):
        self.closed = True


def replay(monkeypatch, messages) -> list:
    """Make every `mavlink_connection(url)` replay `messages`; returns the connections opened."""
    from pymavlink import mavutil

    opened = []

    def connect(url, *args, **kwargs):
        opened.append(ReplayConnection(messages))
        return opened[-1]

    monkeypatch.setattr(mavutil, "mavlink_connection", connect)
    return opened


def write_vehicles_tlog(flights: dict, path) -> None:
    """A telemetry log of several vehicles on one link: `flights` maps a system id to its rounds ((t,
    messages), `quadfdd.mavlink.replay.flight_rounds`); the rounds of all of them in time order, each
    vehicle's packed by its own sender (its own sequence numbers)."""
    import struct

    from pymavlink.dialects.v20 import ardupilotmega as ml

    merged = sorted(((t, system, msgs) for system, rounds in flights.items() for t, msgs in rounds),
                    key=lambda r: (r[0], r[1]))
    senders = {system: ml.MAVLink(None, srcSystem=system, srcComponent=1) for system in flights}
    with open(path, "wb") as fh:
        for t, system, msgs in merged:
            stamp = struct.pack(">Q", int(round(t * 1e6)))
            for msg in msgs:
                fh.write(stamp + pack(msg, senders[system]))
