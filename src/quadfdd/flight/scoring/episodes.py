"""The flight scorer's three rules over its scored samples: the fast rule (persistence of the detection
ratio over its calibrated limit), the slow rule (the trailing mean of that ratio) and the motor rule (the
trailing mean of each motor's own loss over its own limit, `quadfdd.fdd.motor_evidence`; a model
without per-motor limits: of the motor stage's ratio), each turning samples into alarm `Episode`s.

`FlightRules.run` takes a chunk of scored samples at once (any chunking gives the same episodes: the
rules' state is carried in `quadfdd.fdd.rules`' cores) and returns what happened at which sample,
for the scorer to act on in time order.
"""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass

import numpy as np

from quadfdd.fdd import rules
from quadfdd.fdd.motor_evidence import FLIGHT_SLOTS, LEVEL_SLOTS, motor_window, own_explanation
from quadfdd.fdd.rules import (
    ALARM,
    CLEAR,
    SLOW_FILL,
    RuleLimits,
    TrailingWindow,
    mean_state,
    persistence_state,
    sample_span,
)
from quadfdd.flight.scoring.verdict import Episode

#: a chunk this long runs the compiled cores even when numba is not loaded yet (loading it costs about what
#: the plain loops take for this many samples); once loaded, every chunk runs them
COMPILED_MIN_SAMPLES = 200_000

#: the stage each rule watches
STAGE_OF_RULE = {"fast": "detection", "slow": "detection", "motor": "motor"}


@dataclass
class RuleEvent:
    """An episode confirmed (``alarm``) or ended (``clear``) at scored sample `index`; `value` is the fast
    rule's ratio to its limit, or the mean rule's mean, at that sample."""

    index: int
    kind: str
    episode: Episode
    value: float


class EpisodeRule:
    """What the rules share: the episode open now, and the events a core's codes make of a chunk."""

    name: str
    open: Episode | None

    def episode_events(self, t, value, code, start, peak) -> list[RuleEvent]:
        """`RuleEvent`s at the samples where `code` is ALARM (an episode from `start[i]`) or CLEAR; the open
        episode's peak follows the chunk's last sample."""
        out = []
        if code.any():
            for i in np.flatnonzero(code):
                if code[i] == ALARM:
                    self.open = Episode(self.name, float(start[i]), float(t[i]), peak=float(peak[i]))
                    out.append(RuleEvent(int(i), "alarm", self.open, float(value[i])))
                elif code[i] == CLEAR:
                    self.open.stop_s, self.open.peak = float(t[i]), float(peak[i])
                    out.append(RuleEvent(int(i), "clear", self.open, float(value[i])))
                    self.open = None
        if self.open is not None and len(t):
            self.open.peak = float(peak[-1])
        return out


class PersistentRule(EpisodeRule):
    """The fast rule: `k` scored samples (in time at the period `dt`) over the limit."""

    def __init__(self, name: str, k: int, dt: float):
        self.name, self.k = name, max(int(k), 1)
        self.span = sample_span(self.k, dt)
        self.state = persistence_state()
        self.open: Episode | None = None

    def run(self, t, value) -> list[RuleEvent]:
        code, start, peak = cores(len(t)).persistence(t, value, self.k, self.span, self.state)
        return self.events(t, value, code, start, peak)

    def events(self, t, value, code, start, peak) -> list[RuleEvent]:
        """The episodes of the core's outputs over a chunk (`quadfdd.fdd.rules.persistence`): an episode
        starts at the first of its `k` samples."""
        return self.episode_events(t, value, code, start, peak)


class MeanRule(EpisodeRule):
    """A trailing-mean rule: the mean of the last `window_s` seconds of scored samples against `limit`;
    it speaks once the window holds `SLOW_FILL` of the samples it holds at the period `dt`."""

    def __init__(self, name: str, window_s: float, limit: float, dt: float):
        self.name, self.window_s, self.limit = name, float(window_s), float(limit)
        self.need = SLOW_FILL * self.window_s / dt
        self.window = TrailingWindow(int(self.window_s / dt * 1.25) + 8)
        self.state = mean_state()
        self.open: Episode | None = None

    def run(self, t, value) -> tuple[np.ndarray, list[RuleEvent]]:
        """(the mean at every sample, NaN while the window is short; the events)."""
        self.window.reserve(len(t))
        w = self.window
        core = cores(len(t))
        mean = core.trailing_mean_in_time(t, value, self.window_s, self.need, w.times, w.values, w.state)
        code, peak = core.mean_episodes(mean, self.limit, self.state)
        return mean, self.events(t, mean, code, peak)

    def events(self, t, mean, code, peak) -> list[RuleEvent]:
        """The episodes of the core's outputs over a chunk (`quadfdd.fdd.rules.mean_episodes`): an episode
        starts when the mean passes its limit (the window before it is what it explains)."""
        return self.episode_events(t, mean, code, t, peak)


class FlightRules:
    """The fast, slow and motor rules of a flight at the limits of a fitted pipeline (`RuleLimits`). Their
    state arrays are written in place, never replaced: the single-row path may make them views of its
    buffers (`quadfdd.flight.scoring.row.row_path`)."""

    #: at one sample the events are taken in this order (the slow mean, then the fast rule, then the motor)
    ORDER = ("slow", "fast", "motor")

    def __init__(self, limits: RuleLimits, persistence_k: int, dt: float, slow_s: float | None,
                 has_motor: bool, motor_names=None):
        self.limits = limits
        self.fast = PersistentRule("fast", persistence_k, dt)
        self.means: dict[str, MeanRule] = {}
        if limits.slow is not None and slow_s is not None:
            self.means["slow"] = MeanRule("slow", slow_s, limits.slow, dt)
        # the motor rule: each motor's own loss against its own limit (`motor_evidence`), else the motor
        # stage's ratio against one limit
        self.motors: dict[int, MeanRule] = {}
        if has_motor and limits.motors and slow_s is not None:
            self.motors = {c: MeanRule("motor", motor_window(slow_s), lim, dt) for c, lim in limits.motors}
        elif has_motor and limits.motor is not None and slow_s is not None:
            self.means["motor"] = MeanRule("motor", slow_s, limits.motor, dt)
        self.motor_names = motor_names
        # every mean rule's ring and states as rows of arrays, for one call of the rules' cores per chunk
        self.mean_rules = [*self.means.items(), *self.motors.items()]
        #: per mean rule: the peak of its mean over its limit and when (kept for the motors' own rules), then
        #: when it first passed its limit and the sum and count of its mean since (`motor_evidence.LEVEL_SLOTS`),
        #: the sum and count of its mean over the flight (`FLIGHT_SLOTS`)
        self.peaks = np.zeros((len(self.mean_rules), 7))
        self.peaks[:, 1] = self.peaks[:, LEVEL_SLOTS[0]] = np.nan
        self.limit_values = np.array([rule.limit for _, rule in self.mean_rules], dtype=float)
        self.spans = np.array([rule.window_s for _, rule in self.mean_rules], dtype=float)
        self.needs = np.array([rule.need for _, rule in self.mean_rules], dtype=float)
        self.states = np.zeros((len(self.mean_rules), 2))
        self.windows = TrailingWindows(len(self.mean_rules), max([rule.window.times.size for _, rule in self.mean_rules],
                                                              default=1))

    def run(self, t, ratio, motor_ratio=None, own=None) -> tuple[np.ndarray, list[RuleEvent]]:
        """The rules over a chunk of scored samples: `ratio` the detection ratio against the α-limits,
        `motor_ratio` the motor stage's, `own` each motor's own loss (motor -> array). Returns (the slow
        mean per sample, NaN without one; the events in time order, and at one sample in `ORDER`)."""
        t = np.asarray(t, dtype=float)
        ratio = np.asarray(ratio, dtype=float)
        n = len(t)
        inputs = []  # the mean rules' inputs, in `self.mean_rules` order
        for name, _ in self.mean_rules:
            if name == "slow":
                inputs.append(self.limits.slow_input(ratio))
            elif name == "motor":
                inputs.append(np.full(n, np.nan) if motor_ratio is None else np.asarray(motor_ratio, dtype=float))
            else:
                inputs.append(np.asarray(own[name], dtype=float))
        means_in = np.column_stack(inputs) if inputs else np.empty((n, 0))
        fast_value = self.limits.fast_ratio(ratio)
        r = len(self.mean_rules)
        mean, code, peak = np.empty((n, r)), np.empty((n, r), dtype=np.int8), np.empty((n, r))
        w = self.windows
        w.reserve(n)
        f_code, f_start, f_peak = cores(n).flight_rules(
            t, fast_value, self.fast.k, self.fast.span, self.fast.state, means_in, self.limit_values, self.spans, self.needs,
            w.times, w.values, w.state, self.states, mean, code, peak)
        for j, (name, rule) in enumerate(self.mean_rules):
            if name not in ("slow", "motor"):
                self._peak(j, t, mean[:, j] / rule.limit)
        return self.collect(t, fast_value, f_code, f_start, f_peak, mean, code, peak)

    @property
    def motor_levels(self) -> dict:
        """Motor -> (its mean's mean since it first passed its limit, when it first passed) for every motor
        whose mean passed."""
        first, total, count = LEVEL_SLOTS
        return {name: (float(self.peaks[j, total] / self.peaks[j, count]), float(self.peaks[j, first]))
                for j, (name, _) in enumerate(self.mean_rules)
                if name not in ("slow", "motor") and self.peaks[j, count] > 0}

    @property
    def motor_flight_levels(self) -> dict:
        """Motor -> the mean of its trailing mean over the flight's scored samples."""
        total, count = FLIGHT_SLOTS
        return {name: float(self.peaks[j, total] / self.peaks[j, count]) for j, (name, _) in enumerate(self.mean_rules)
                if name not in ("slow", "motor") and self.peaks[j, count] > 0}

    @property
    def motor_peaks(self) -> dict:
        """Motor -> (the peak of its own mean over its limit, when; None before any)."""
        return {name: (float(self.peaks[j, 0]), None if np.isnan(self.peaks[j, 1]) else float(self.peaks[j, 1]))
                for j, (name, _) in enumerate(self.mean_rules) if name not in ("slow", "motor")}

    def collect(self, t, fast_value, f_code, f_start, f_peak, mean, code, peak) -> tuple[np.ndarray, list[RuleEvent]]:
        """The episodes of the cores' outputs over a chunk of scored samples at times `t`: the fast rule's
        (code, start, peak) of `fast_value`, each mean rule's mean, code and peak (columns in the order of
        `arrays`). Returns what `run` returns."""
        n = len(t)
        slow = mean[:, 0] if "slow" in self.means else np.full(n, np.nan)
        if not (f_code.any() or code.any()):  # most chunks: no rule spoke, the open episodes' peaks move on
            for j, rule in enumerate([self.fast, *(r for _, r in self.mean_rules)]):
                if rule.open is not None and n:
                    rule.open.peak = float(f_peak[-1] if j == 0 else peak[-1, j - 1])
            return slow, []
        events = {name: [] for name in self.ORDER}
        events["fast"] = self.fast.events(t, fast_value, f_code, f_start, f_peak)
        for j, (name, rule) in enumerate(self.mean_rules):
            found = rule.events(t, mean[:, j], code[:, j], peak[:, j])
            if name in ("slow", "motor"):
                events[name] = found
                continue
            for e in found:
                if e.kind == "alarm":
                    e.episode.explanation = own_explanation(name, e.value, rule.limit, rule.window_s, self.motor_names)
            events["motor"] += found
        rank = {name: j for j, name in enumerate(self.ORDER)}
        merged = sorted((e for name in self.ORDER for e in events[name]), key=lambda e: (e.index, rank[e.episode.rule]))
        return slow, merged

    def _peak(self, j: int, t, ratio) -> None:
        ok = np.isfinite(ratio)
        if ok.any():
            i = int(np.argmax(np.where(ok, ratio, -np.inf)))
            if ratio[i] > self.peaks[j, 0]:
                self.peaks[j, :2] = ratio[i], t[i]
        # the level since the first passing, as the compiled core keeps it (`sample_core.scored_rules`)
        first, total, count = LEVEL_SLOTS
        limit = self.limit_values[j]
        self.peaks[j, FLIGHT_SLOTS[0]] = _added_in_order(self.peaks[j, FLIGHT_SLOTS[0]], ratio[ok] * limit)
        self.peaks[j, FLIGHT_SLOTS[1]] += float(np.sum(ok))
        rows = np.flatnonzero(ok)
        if self.peaks[j, first] != self.peaks[j, first]:  # not passed yet: from the first row over 1 on
            over = rows[ratio[rows] > 1.0]
            if not over.size:
                return
            self.peaks[j, first] = t[over[0]]
            rows = rows[rows >= over[0]]
        if rows.size:
            self.peaks[j, total] = _added_in_order(self.peaks[j, total], ratio[rows] * limit)
            self.peaks[j, count] += float(rows.size)

    def sync_peaks(self) -> None:
        """The open episodes' peaks from the rules' states (where `collect` moves them at every chunk: the
        single-row path, which calls no `collect` on a row where no rule spoke, leaves them there)."""
        if self.fast.open is not None:
            self.fast.open.peak = float(self.fast.state[rules.PEAK_SLOT])
        for j, (_, rule) in enumerate(self.mean_rules):
            if rule.open is not None:
                rule.open.peak = float(self.states[j, rules.MEAN_PEAK_SLOT])

    def open_episodes(self) -> list[Episode]:
        return [r.open for r in (self.fast, *self.means.values(), *self.motors.values()) if r.open is not None]


class TrailingWindows:
    """The rings of several trailing means (`quadfdd.fdd.rules.TrailingWindow`) as the rows of two arrays,
    with one state row each; `reserve` grows them all before a chunk, so that the cores never allocate."""

    def __init__(self, rows: int, capacity: int = 64):
        cap = max(int(capacity), 1)
        self.times, self.values = np.zeros((rows, cap)), np.zeros((rows, cap))
        self.state = np.zeros((rows, 3))

    def reserve(self, more: int) -> None:
        """Room for `more` samples on top of those each ring holds."""
        cap = self.times.shape[1]
        held = self.state[:, 1].astype(int) if len(self.state) else np.zeros(0, dtype=int)
        if not held.size or int(held.max()) + more <= cap:
            return
        new = max(2 * cap, int(held.max()) + more)
        times, values = np.zeros((len(held), new)), np.zeros((len(held), new))
        for r, h in enumerate(held):
            order = (int(self.state[r, 0]) + np.arange(h)) % cap
            times[r, :h], values[r, :h] = self.times[r, order], self.values[r, order]
            self.state[r, 0] = 0.0
        self.times, self.values = times, values


def cores(n: int):
    """The rules' cores for a chunk of `n` samples: compiled (`quadfdd.fdd.rules_compiled`, the same
    functions) when numba is loaded or the chunk is long, else the plain loops of `quadfdd.fdd.rules`."""
    if "numba" in sys.modules or n >= COMPILED_MIN_SAMPLES:
        return _compiled() or rules
    return rules


@functools.cache
def _compiled():
    try:
        from quadfdd.fdd import rules_compiled
    except ImportError:
        return None
    return rules_compiled


def _added_in_order(total: float, values) -> float:
    """`total` plus `values` added one at a time in their order (a cumulative sum: numpy's `sum` adds pairwise,
    which rounds otherwise), as the compiled core adds them (`sample_core.scored_rules`)."""
    return float(np.cumsum(np.concatenate([[total], values]))[-1]) if len(values) else float(total)
