"""The rules of the causal flight scorer: persistence in time, trailing means, and what they report."""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field

#: the slow mean speaks once its window holds this share of the samples it would hold at the model's rate
SLOW_FILL = 0.8


@dataclass
class Episode:
    """An alarm episode of one rule: when it started (first sample over), when it was confirmed
    (persistent), when it ended (None while open)."""

    rule: str
    start_s: float
    confirmed_s: float
    stop_s: float | None = None
    peak: float = 0.0
    explanation: dict | None = None

    def to_dict(self) -> dict:
        return asdict(self)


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


class PersistenceRule:
    """Persistence of one rule over the scored samples, in time: an episode starts when the samples over
    its limit have lasted `k` samples at the model's period `dt` (at least 2 samples; dated at the first
    of them) and ends when as long a stretch is back inside. In time rather than in samples, so that a
    stream at another rate than the log's, or with jitter, keeps the persistence in seconds; at the
    model's own rate it is exactly `k` consecutive samples."""

    def __init__(self, name: str, k: int, dt: float):
        self.name, self.k = name, max(int(k), 1)
        self.span = (self.k - 1) * dt - 0.5 * dt  # first to last sample of a persistent stretch, less half a period
        self.over = self.under = 0
        self.first_over = self.first_under = None
        self.open: Episode | None = None

    def _lasted(self, n: int, since: float, t: float) -> bool:
        return n >= self.k if self.k <= 1 else (n >= 2 and t - since >= self.span)

    def step(self, t: float, value: float):
        """Returns "alarm", "clear" or None."""
        if value > 1.0:
            if self.over == 0:
                self.first_over = t
            self.over += 1
            self.under = 0
            if self.open is not None:
                self.open.peak = max(self.open.peak, value)
            elif self._lasted(self.over, self.first_over, t):
                self.open = Episode(self.name, self.first_over, t, peak=value)
                return "alarm"
        else:
            if self.under == 0:
                self.first_under = t
            self.over = 0
            self.under += 1
            if self.open is not None and self._lasted(self.under, self.first_under, t):
                self.open.stop_s = t
                return "clear"
        return None


class MeanRule:
    """The mean of a ratio over the scored samples of the last `window_s` seconds against `limit`; it
    speaks once the window holds `SLOW_FILL` of the samples it holds at the model's rate."""

    def __init__(self, window_s: float, limit: float, dt: float):
        self.window_s, self.limit = window_s, limit
        self.need = SLOW_FILL * window_s / dt
        self.window = deque()
        self.total = 0.0
        self.open: Episode | None = None

    def step(self, t: float, r: float) -> float | None:
        self.window.append((t, r))
        self.total += r
        while self.window and self.window[0][0] <= t - self.window_s + 1e-9:
            self.total -= self.window.popleft()[1]
        if len(self.window) < self.need:
            return None
        return self.total / len(self.window)
