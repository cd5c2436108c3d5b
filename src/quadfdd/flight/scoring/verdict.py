"""What the causal flight scorer finds, typed: alarm episodes, events, sample counts, a loss of control and
the flight's `Verdict`.

The scorer (`quadfdd.flight.scoring.scorer`), the live monitor (`quadfdd.flight.live`), the log's result
(`quadfdd.flight.log_score.LogScore`, a `Verdict` with what the log adds) and the reports read these
objects. `to_dict` gives the JSON form; ``obj["name"]`` reads a field by its JSON name (a result is
often handled as the JSON document it prints as).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields


class _ByName:
    """Read access to a dataclass's fields by name, as in its JSON form."""

    def __getitem__(self, name: str):
        if name not in self._names():
            raise KeyError(name)
        return getattr(self, name)

    def get(self, name: str, default=None):
        return getattr(self, name) if name in self._names() else default

    def keys(self):
        return list(self._names())

    @classmethod
    def _names(cls) -> tuple:
        return tuple(f.name for f in fields(cls))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Episode(_ByName):
    """An alarm episode of one rule: when it started (first sample over), when it was confirmed
    (persistent), when it ended (None while open), its peak (x its limit), its explanation (channels,
    components, evidence: `quadfdd.flight.scoring.explain.explain`)."""

    rule: str
    start_s: float
    confirmed_s: float
    stop_s: float | None = None
    peak: float = 0.0
    explanation: dict | None = None


@dataclass
class ScorerEvent:
    """What the scorer reports as it happens: ``alarm``, ``clear``, ``explanation``, ``loss of control``."""

    kind: str
    t: float
    stage: str
    message: str
    data: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "t": self.t, "stage": self.stage, "message": self.message, **self.data}


@dataclass
class Counts(_ByName):
    """Samples of a flight: seen, skipped (and why) and scored."""

    seen: int = 0
    unusable: int = 0  # a value the model reads is missing or not finite
    no_setpoint: int = 0  # an angle scored as its tracking error has no setpoint
    grounded: int = 0  # disarmed, landed or below the minimum throttle
    airborne: int = 0
    settling: int = 0  # within the take-off transient
    outside: int = 0  # outside the operating envelope
    repaired: int = 0  # repaired by the log reader
    scored: int = 0

    def __eq__(self, other):
        if isinstance(other, dict):
            return self.to_dict() == other
        return isinstance(other, Counts) and self.to_dict() == other.to_dict()


@dataclass
class LossOfControl(_ByName):
    """When the attitude error left the flyable range: the channel, the errors (deg: yaw, pitch, roll), the
    motors pinned at their maximum before it (motor -> seconds) and the one named."""

    t: float
    channel: str
    error_deg: list
    pinned: dict
    components: list
    component_names: list


@dataclass(kw_only=True)
class Verdict(_ByName):
    """The verdict of one flight (`FlightScorer.close`).

    Attributes
    ----------
    status : str
        ``fault`` (a loss of control, or any alarm episode), ``no fault`` or ``inconclusive``.
    reason : str
        Why inconclusive (empty otherwise).
    detected : bool
        Whether any rule alarmed (or the vehicle lost control).
    first_alarm_s : float or None
        Start of the first episode.
    first_rule : str or None
        Its rule: ``fast``, ``slow``, ``motor`` or ``loss of control``.
    episodes : list of Episode
        Every episode, in time order.
    channels, component_type, components, component_names, evidence
        The first episode's explanation (with a later loss of control's evidence).
    loss_of_control : LossOfControl or None
    outside_share, repaired_share : float
        Shares of the airborne samples (past the take-off transient) outside the envelope, and repaired.
    counts : Counts
    alarms_per_minute : float
        Episodes per minute of scored flight.
    scored_from_s, scored_to_s : float or None
        Time span of the airborne samples.
    likeliest : dict or None
        The motor whose level over the flight lies most healthy level spreads over its healthy mean, named or
        not: ``motor``, ``level`` (its mean own loss, a share of thrust), ``level_spreads``,
        ``healthy_probability`` (the chance a healthy flight's level reaches it), ``level_limit`` (the level
        naming it on its level needs), and ``motors``, the same for every motor
        (`quadfdd.fdd.motor_evidence.likeliest_motor`); None without per-motor calibrations.
    """

    status: str
    reason: str = ""
    detected: bool = False
    first_alarm_s: float | None = None
    first_rule: str | None = None
    episodes: list = field(default_factory=list)
    channels: list = field(default_factory=list)
    component_type: str = "none"
    components: list = field(default_factory=list)
    component_names: list = field(default_factory=list)
    evidence: list = field(default_factory=list)
    loss_of_control: LossOfControl | None = None
    outside_share: float = 0.0
    repaired_share: float = 0.0
    counts: Counts = field(default_factory=Counts)
    alarms_per_minute: float = 0.0
    scored_from_s: float | None = None
    scored_to_s: float | None = None
    likeliest: dict | None = None

    def verdict_fields(self) -> dict:
        """This verdict's fields as they are (not converted), to build a result that extends it."""
        return {f.name: getattr(self, f.name) for f in fields(Verdict)}
