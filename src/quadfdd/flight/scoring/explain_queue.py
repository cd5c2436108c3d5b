"""The flight scorer's explanations: the recent airborne samples, and each alarm episode explained once its
window has passed (`quadfdd.flight.scoring.explain.explain`, at once or off the sample path in a worker)."""

from __future__ import annotations

from collections import deque

import numpy as np

from quadfdd.flight.scoring.explain import SATURATION_WINDOW_S, explain
from quadfdd.flight.scoring.verdict import Episode, ScorerEvent

#: a normalised motor command at or above this counts as pinned at its maximum
SATURATED_COMMAND = 0.98
#: explanations kept per flight (every episode start is explained up to this many)
MAX_EXPLANATIONS = 50


class RecentSamples:
    """The airborne samples of the last `keep_s` seconds: (t, scored, row vector, detection ratio, motor
    ratio); the row vector holds the angles, the normalised commands, then every scored stage's variables."""

    def __init__(self, keep_s: float, n_motors: int, dt: float):
        self.keep_s, self.n_motors, self.dt = keep_s, n_motors, dt
        self.rows = deque()

    def add(self, t: float, scored: bool, vector, ratio: float, motor_ratio: float) -> None:
        self.rows.append((t, scored, vector, ratio, motor_ratio))
        while self.rows and self.rows[0][0] < t - self.keep_s:
            self.rows.popleft()

    def pinned(self, t: float) -> dict:
        """Motor -> seconds at its maximum command within `SATURATION_WINDOW_S` before `t`."""
        m = self.n_motors
        out = {}
        rows = [r[2][3:3 + m] for r in self.rows if t - SATURATION_WINDOW_S - 1e-9 <= r[0] <= t + 1e-9]
        if not rows:
            return out
        cmd = np.vstack(rows)
        for j in range(m):
            k = int(np.sum(cmd[:, j] >= SATURATED_COMMAND))
            if k:
                out[j + 1] = round(k * self.dt, 6)
        return out


class Explainer:
    """Explains alarm episodes from the recent samples once their window has passed.

    `explain_now(function, *args)` returns a handle whose ``result()`` is the explanation (default: computed
    at once); `mean_limits` holds each mean rule's limit (its episode explains the samples over it)."""

    def __init__(self, fdd, stages, recent: RecentSamples, mean_limits: dict, explain_now=None):
        self.fdd, self.stages, self.recent = fdd, list(stages), recent
        self.mean_limits = dict(mean_limits)
        self._explain_now = explain_now
        self._pending: list = []  # (episode, its window's first and last time) not yet explained
        self._handles: list = []  # (episode, its explanation being computed)

    def add(self, ep: Episode, window_start: float, window_end: float, explained: int) -> bool:
        """Explain `ep` over its window, unless `MAX_EXPLANATIONS` are waiting or (`explained`) done;
        returns whether it will be."""
        if len(self._pending) + explained >= MAX_EXPLANATIONS:
            return False
        self._pending.append((ep, window_start, window_end))
        return True

    def due(self, t: float, final: bool = False) -> list[ScorerEvent]:
        """Explain the episodes whose window has passed at `t` (every one with `final`); returns the events
        of the explanations that are ready."""
        if not self._pending and not self._handles:  # nothing waits (most samples): no work on the sample path
            return []
        still = []
        for ep, a, b in self._pending:
            if final or t >= b:
                rows = [r for r in self.recent.rows if a - 1e-9 <= r[0] <= b + 1e-9 and r[1]]
                if ep.rule in self.mean_limits:
                    # a mean rule explains the samples that raised its mean (those over its limit)
                    col, limit = (3 if ep.rule == "slow" else 4), self.mean_limits[ep.rule]
                    rows = [r for r in rows if r[col] > limit] or rows
                if not rows:
                    rows = [r for r in self.recent.rows if r[0] <= b + 1e-9][-1:]
                tt = np.array([r[0] for r in rows])
                vec = np.vstack([r[2] for r in rows])
                sat = self.recent.pinned(ep.start_s)
                handle = self._submit(explain, self.fdd, self.stages, tt, vec, self.recent.n_motors, ep.rule, sat)
                self._handles.append((ep, handle))
            else:
                still.append((ep, a, b))
        self._pending = still
        return self.collect()

    def _submit(self, fn, *args):
        if self._explain_now is None:
            return _Done(fn(*args))
        return self._explain_now(fn, *args)

    def collect(self, wait: bool = False) -> list[ScorerEvent]:
        """Attach the explanations that are ready (all of them with `wait`); returns their events."""
        left, events = [], []
        for ep, handle in self._handles:
            if wait or handle.done():
                ep.explanation = handle.result()
                events.append(ScorerEvent("explanation", ep.confirmed_s, "fine", ep.explanation["verdict"],
                                          {"rule": ep.rule, "start_s": ep.start_s,
                                           **{k: ep.explanation[k] for k in
                                              ("channels", "component_type", "components", "component_names")}}))
            else:
                left.append((ep, handle))
        self._handles = left
        return events


class _Done:
    """A result already computed, with the interface of a future."""

    def __init__(self, value):
        self.value = value

    def done(self) -> bool:
        return True

    def result(self):
        return self.value
