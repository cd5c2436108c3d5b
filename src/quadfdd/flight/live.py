"""Scoring a live sample stream with a fitted `FlightFDD` (`quadfdd live`): the causal flight scorer
of `quadfdd log`, fed one sample at a time.

Each sample (a dict with the columns of a flight-log frame, as `quadfdd.mavlink.stream` yields
them) goes to the same `quadfdd.flight.scoring.scorer.FlightScorer` that scores a recorded log, so a
replayed flight gives the alarms, explanations and verdict that `quadfdd log` gives on it. What the
stream adds is its own timing, which the monitor handles before the scorer sees a sample:

- samples are placed by their own time stamps; one that does not move time forward (a duplicate or a
  message that arrived out of order) is dropped and counted;
- the stream's rate is measured over its first `RATE_SAMPLES` time steps (median); jitter and
  dropped messages change nothing, but a rate outside `RATE_RANGE` × the model's is refused once with
  the reason (every limit and window of the model is set at its rate);
- samples the link lost are what an offline reader repairs: a step between two samples longer than
  `LOST_PERIODS` periods of the stream's rate (one sample or more lost) is bridged, as the time base of
  a log bridges the packets a lossy stream lost, by rows interpolated between them and marked
  ``repaired`` (values held where they do not interpolate); the scorer counts them as a log's repaired
  rows, never scores them, and the flight is inconclusive when they are most of it (the same rule
  offline and live; the stream marks a sample holding a lost motor output or setpoint the same way). At most `MAX_BRIDGE_S` of rows are put in
  one gap (spread over it), so that a long silence costs a bounded update;
- explanations run in a worker thread (``background=True``), off the sample path: `update` returns
  their events on a later call, and `close` waits for the rest.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.flight.scoring.verdict import ScorerEvent, Verdict
from quadfdd.mavlink.roles import LOST_PERIODS

#: time steps over which the stream's rate is measured
RATE_SAMPLES = 20
#: the stream's rate must lie within this range of the model's
RATE_RANGE = (0.5, 2.0)
#: at most this many seconds of rows (at the stream's rate) bridge one gap
MAX_BRIDGE_S = 60.0


#: what the live monitor reports: the scorer's own events, ``explanation`` and ``loss of control`` reported
#: as ``verdict`` (an episode's explanation, or the verdict a loss of control is)
LiveEvent = ScorerEvent


def _live_event(event) -> LiveEvent:
    kind = {"explanation": "verdict", "loss of control": "verdict"}.get(event.kind, event.kind)
    data = dict(event.data)
    if event.kind == "loss of control":
        data.setdefault("status", "fault")
    return LiveEvent(kind, float(event.t), event.stage, event.message, data)


class LiveMonitor:
    """Scores samples one by one with a fitted `FlightFDD`, through the causal flight scorer.

    Parameters
    ----------
    model : FlightFDD
        Fitted.
    background : bool, default False
        Explain alarm episodes in a worker thread, so that `update` never waits for an explanation;
        its event is then returned by the first `update` after it is ready, or by `close`.
    keep_series : bool, default False
        Keep every scored sample's statistics (memory grows with the flight; a stream keeps counts).

    Attributes
    ----------
    n_seen, n_scored : int
        Samples received, and scored by the rules.
    n_skipped : int
        Samples the scorer could not use (a value missing or not finite).
    n_out_of_order : int
        Samples dropped because their time stamp did not move forward (duplicates, late messages).
    events : list of LiveEvent
    verdict : Verdict
        The flight's verdict (`FlightScorer.verdict`), set by `close`.
    """

    def __init__(self, model, background: bool = False, keep_series: bool = False):
        self.model = model
        self.background = bool(background)
        executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="quadfdd-explain") if background else None
        try:  # the model checks that it is fitted
            # a stream runs for minutes: its samples go through the compiled core (loaded once, at the start)
            self.scorer = model.scorer(keep_series=keep_series, use_core=True,
                                       explain_now=executor.submit if executor is not None else None)
        except Exception:
            if executor is not None:
                executor.shutdown()
            raise
        self._executor = executor
        # what the first samples would otherwise wait for: the row path's compiled code, the worker thread
        self.scorer.prepare_rows()
        if executor is not None:
            executor.submit(int).result()
        self.stages = list(self.scorer.stages)
        self.n_motors = model.airframe_.n_motors
        self.events: list[LiveEvent] = []
        self.n_seen = self.n_out_of_order = 0
        self._last_t = None
        self._last_sample = None  # the previous sample (the start of a bridged gap)
        self._gap_s = None  # a step longer than this is a gap to bridge (once the rate is known)
        self.n_bridged = 0  # rows put into the gaps the link left (repaired, never scored)
        self._steps: list[float] = []
        self.rate_hz = None
        self._closed = False

    @property
    def n_scored(self) -> int:
        return self.scorer.counts.scored

    @property
    def n_skipped(self) -> int:
        c = self.scorer.counts
        return c.unusable + c.no_setpoint

    def update(self, sample: dict) -> list[LiveEvent]:
        """Score one sample; returns the events it caused (often none)."""
        self.n_seen += 1
        try:
            t = float(sample[schema.TIME])
        except (KeyError, TypeError, ValueError):
            self.scorer.skip_unreadable()
            return []
        last = self._last_t
        if not t - t == 0.0 or (last is not None and t <= last):  # not finite, or not moving time forward
            self.n_out_of_order += 1
            return []
        if last is not None and self.rate_hz is None:
            self._steps.append(t - last)
            if len(self._steps) >= RATE_SAMPLES:
                self._check_rate()
        events = []
        if self._gap_s is not None and t - last > self._gap_s and self._last_sample is not None:
            events += self.scorer.update(bridge(_numbers(self._last_sample), _numbers(sample), self.rate_hz))
            self.n_bridged += len_bridge(last, t, self.rate_hz)
        # (a copy: the bridge of a later gap reads it, whatever the caller does with its mapping)
        self._last_t, self._last_sample = t, dict(sample)
        # the scorer attaches the explanations its worker has finished as it scores each sample
        events += self.scorer.update_row(sample)
        if not events:  # most samples
            return events
        events = [_live_event(e) for e in events]
        self.events += events
        return events

    def _check_rate(self) -> None:
        rate = 1.0 / max(float(np.median(self._steps)), 1e-9)
        self.rate_hz = rate
        self._gap_s = LOST_PERIODS / rate
        lo, hi = RATE_RANGE
        if not lo * self.model.rate_hz_ <= rate <= hi * self.model.rate_hz_:
            raise QuadfddError(f"the stream sends samples at {rate:.3g} Hz, the model was fitted at "
                               f"{self.model.rate_hz_:g} Hz (more than {hi:g} x apart): its limits and windows are set "
                               "at its rate; fit a model on logs at the stream's rate")

    def close(self) -> list[LiveEvent]:
        """Finish the flight: wait for the explanations still being computed; returns their events."""
        if self._closed:
            return []
        events = [_live_event(e) for e in self.scorer.close()]
        self.verdict: Verdict = self.scorer.verdict
        if self._executor is not None:
            self._executor.shutdown()
        self._closed = True
        self.events += events
        return events

    def summary(self) -> dict:
        """What the stream held and the flight's verdict (the same fields as `quadfdd log`'s)."""
        if not self._closed:
            self.close()
        v = self.verdict
        shown = ("status", "reason", "first_alarm_s", "first_rule", "channels", "component_type", "components",
                 "component_names", "outside_share", "repaired_share", "loss_of_control")
        return {"samples": self.n_seen, "scored": self.n_scored, "skipped": self.n_skipped,
                "out_of_order": self.n_out_of_order, "bridged": self.n_bridged, "rate_hz": self.rate_hz,
                "counts": v.counts.to_dict(),
                **{k: v[k] for k in shown},
                "episodes": [{k: e[k] for k in ("rule", "start_s", "confirmed_s", "stop_s")} for e in v.episodes],
                "alarms": sum(e.kind == "alarm" for e in self.events)}


def len_bridge(t0: float, t1: float, rate_hz: float) -> int:
    """Rows that bridge the gap from `t0` to `t1` (s) at `rate_hz` (at most `MAX_BRIDGE_S` of them)."""
    return max(0, min(int(round((t1 - t0) * rate_hz)) - 1, int(MAX_BRIDGE_S * rate_hz)))


def bridge(before: dict, after: dict, rate_hz: float) -> dict:
    """Rows between two samples (columns of one value or one row each) `LOST_PERIODS` or more periods apart: time and
    every finite number interpolated, anything else (flags, unknowns) held from `before`; all ``repaired``."""
    before = {k: np.atleast_1d(v) for k, v in before.items()}
    after = {k: np.atleast_1d(v) for k, v in after.items()}
    t0, t1 = float(before[schema.TIME][0]), float(after[schema.TIME][0])
    n = len_bridge(t0, t1, rate_hz)
    frac = np.arange(1, n + 1) / (n + 1)
    rows = {}
    for k, v in before.items():
        a, b = v[0], after.get(k, v)[0]
        numbers = all(isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))
                      for x in (a, b))
        if numbers and np.isfinite(a) and np.isfinite(b):
            rows[k] = a + (b - a) * frac
        else:
            rows[k] = np.repeat(v, n)
    rows["repaired"] = np.ones(n, dtype=bool)
    return rows


def _numbers(sample: dict) -> dict:
    """A sample's values as the scorer reads them (None -> NaN: unknown; booleans stay booleans)."""
    return {k: np.nan if v is None else v for k, v in sample.items()}
