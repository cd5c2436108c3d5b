"""A MAVLink connection that replays packed messages through pymavlink's parser, for tests that must
not depend on UDP delivery or the machine's load (the wire format is still exercised)."""

from __future__ import annotations

from collections import deque


class ReplayConnection:
    """What `pymavlink.mavutil.mavlink_connection` returns, reduced to what the stream reader uses.

    Parameters
    ----------
    messages : iterable of MAVLink messages or of bytes
        Messages are packed and parsed back; bytes (a damaged datagram) go to the parser as they are.
    """

    def __init__(self, messages):
        from pymavlink.dialects.v20 import ardupilotmega as ml

        sender = ml.MAVLink(None, srcSystem=1, srcComponent=1)
        parser = ml.MAVLink(None)
        parser.robust_parsing = True  # a damaged datagram is BAD_DATA, as on a real link
        self.queue = deque()
        for m in messages:
            data = m if isinstance(m, (bytes, bytearray)) else m.pack(sender)
            self.queue.extend(parser.parse_buffer(bytes(data)) or [])
        self.closed = False

    def recv_match(self, type=None, blocking=False, timeout=None):  # noqa: A002 - pymavlink's name
        while self.queue:
            msg = self.queue.popleft()
            if type is None or msg.get_type() in type:
                return msg
        return None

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
