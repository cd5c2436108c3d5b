"""Live events told to the ground station as MAVLink STATUSTEXT (`quadfdd live --notify`).

Every ground station (Mission Planner, QGroundControl, MAVProxy) shows STATUSTEXT messages in its
message list and speaks or flashes the severe ones. An event (the dict of a live event: ``kind``, ``t``,
``stage``, ``message`` and its data) becomes one message of at most `STATUSTEXT_LEN` ASCII characters:

==========================  ==========  ===========================================
event                       severity    text (examples)
==========================  ==========  ===========================================
verdict naming a fault      CRITICAL    ``FDD: motor 1 fault (eff 0.62)``,
                                        ``FDD: loss of control (roll error 48 deg)``,
                                        ``FDD: motor 1 pinned at its maximum``
other verdicts              NOTICE      ``FDD: no fault``, ``FDD: inconclusive: ...``
alarm                       WARNING     ``FDD: detection alarm (3.2x limit)``
clear                       INFO        ``FDD: detection clear``
==========================  ==========  ===========================================

A verdict names a fault when it is one: an episode's explanation that begins ``fault`` (the monitors'
fine level) or ``motor fault:`` (a motor's own loss past its limit), a loss of control (``status``
``fault``), or a motor pinned at its maximum (a motor named by the plausibility rule). Implausible
signals of a sensor or of the logging are not a fault of the vehicle: NOTICE.

Rate limit: at most one message per `MIN_INTERVAL_S` of the stream's time. A fault verdict that finds
the slot taken waits for the next one (it is never dropped); any other message that finds it taken is
dropped and counted. The messages are sent from the vehicle's system id as its onboard computer
(component 191), so that the ground station files them under the vehicle; over UDP they go to the
address the vehicle's valid packets came from (`SampleStream.send_to_vehicle`), never to whoever sent
the last datagram, and wait while no valid packet has come.
"""

from __future__ import annotations

import unicodedata
from collections import Counter, deque

STATUSTEXT_LEN = 50
MIN_INTERVAL_S = 1.0
MAV_SEVERITY = {"CRITICAL": 2, "WARNING": 4, "NOTICE": 5, "INFO": 6}
MAV_COMP_ID_ONBOARD_COMPUTER = 191
PREFIX = "FDD: "
#: how the explanations naming a fault begin: the fine level's ``fault in ...`` and a motor's own ``motor fault: ...``
FAULT_WORDS = ("fault", "motor fault")


def ascii_text(text: str, limit: int = STATUSTEXT_LEN) -> str:
    """`text` in printable ASCII (accents dropped, other symbols as '?'), at most `limit` characters."""
    replacements = {"−": "-", "×": "x", "²": "2", "…": "..."}
    text = "".join(replacements.get(c, c) for c in text)
    text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode()
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3].rstrip() + "..."


def statustext(event: dict) -> tuple[str, str]:
    """(severity name, text) telling `event` (see the module docstring)."""
    kind, stage = event.get("kind"), event.get("stage", "")
    if kind == "alarm":
        ratio = event.get("ratio")
        detail = f" ({ratio:.1f}x limit)" if isinstance(ratio, (int, float)) else ""
        return "WARNING", ascii_text(f"{PREFIX}{stage} alarm{detail}")
    if kind == "clear":
        return "INFO", ascii_text(f"{PREFIX}{stage} clear")
    message = str(event.get("message", ""))
    verdict = str(event.get("verdict", message))
    if verdict.startswith(FAULT_WORDS):
        return "CRITICAL", ascii_text(PREFIX + _fault_text(event))
    if event.get("status") == "fault" or (event.get("component_type") == "motor" and event.get("components")):
        return "CRITICAL", ascii_text(PREFIX + message)  # a loss of control, a pinned motor: their own words
    return "NOTICE", ascii_text(PREFIX + message)


def _fault_text(event: dict) -> str:
    names = [str(n) for n in event.get("component_names") or []]
    channels = [str(c) for c in event.get("channels") or []]
    if names:
        text = f"{', '.join(names)} fault"
    elif channels:
        text = f"fault in {'/'.join(channels)}"
    else:
        text = "fault"
    eff = _effectiveness(event, names)
    return text + (f" (eff {eff:.2f})" if eff is not None else "")


def _effectiveness(event, names):
    """The estimated effectiveness of the first named component, when the event carries one."""
    value = event.get("effectiveness")
    if isinstance(value, dict) and names:
        value = value.get(names[0])
    elif isinstance(value, (list, tuple)) and value:
        value = value[0]
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


class Notifier:
    """Sends live events as STATUSTEXT on a pymavlink connection, rate-limited.

    Parameters
    ----------
    conn
        The vehicle's link (what `quadfdd.mavlink.stream.mavlink_samples` opened).
    min_interval_s : float
        Stream seconds between two messages.
    send : callable or None
        ``send(buf) -> bool`` puts a packed message on the link, False when it cannot yet (no address
        to send to: the message waits); default ``conn.write``.

    Attributes
    ----------
    sent : list of (t, severity, text)
    counts : collections.Counter
        ``sent``, ``dropped`` (rate limit), ``sent_<SEVERITY>``.
    """

    def __init__(self, conn, min_interval_s: float = MIN_INTERVAL_S, send=None):
        self.conn = conn
        self.send = send
        self.min_interval_s = min_interval_s
        self.sent: list[tuple[float, str, str]] = []
        self.counts = Counter()
        self._waiting: deque = deque()  # fault verdicts waiting for a slot
        self._last_t = None

    def notify(self, event: dict, system=None) -> None:
        """Tell `event` now if the rate limit allows; a fault verdict waits, anything else is dropped."""
        severity, text = statustext(event)
        t = float(event.get("t", 0.0))
        self.tick(t, system)
        if self._free(t) and self._send(t, severity, text, system):
            return
        if severity == "CRITICAL":
            self._waiting.append((severity, text))
        else:
            self.counts["dropped"] += 1

    def tick(self, t: float, system=None) -> None:
        """Send the waiting fault verdict whose slot has come (call with each sample's time)."""
        if self._waiting and self._free(t) and self._send(t, *self._waiting[0], system):
            self._waiting.popleft()

    def close(self, system=None) -> None:
        """Send every waiting fault verdict (the stream ended: no later slot will come)."""
        while self._waiting and self._send(self._last_t or 0.0, *self._waiting[0], system):
            self._waiting.popleft()
        self.counts["unsent"] += len(self._waiting)

    def summary(self) -> dict:
        return {"sent": self.counts["sent"], "dropped": self.counts["dropped"],
                "min_interval_s": self.min_interval_s, "unsent": self.counts["unsent"]}

    def _free(self, t) -> bool:
        return self._last_t is None or t - self._last_t >= self.min_interval_s

    def _send(self, t, severity, text, system) -> bool:
        mav = self.conn.mav
        if system is not None:
            mav.srcSystem = system
        mav.srcComponent = MAV_COMP_ID_ONBOARD_COMPUTER
        buf = mav.statustext_encode(MAV_SEVERITY[severity], text.encode("ascii")).pack(mav)
        if self.send is None:
            self.conn.write(buf)
        elif not self.send(buf):
            return False  # no valid packet of the vehicle yet: nowhere to send
        mav.seq = (mav.seq + 1) % 256
        self._last_t = t
        self.sent.append((t, severity, text))
        self.counts["sent"] += 1
        self.counts[f"sent_{severity}"] += 1
        return True
