"""The flight scorer's explanations: the recent airborne samples, and each alarm episode explained once its
window has passed (`quadfdd.flight.scoring.explain.explain`, at once or off the sample path in a worker)."""

from __future__ import annotations

import numpy as np

from quadfdd.flight.scoring.explain import SATURATION_WINDOW_S, explain
from quadfdd.flight.scoring.verdict import Episode, ScorerEvent

#: a normalised motor command at or above this counts as pinned at its maximum
SATURATED_COMMAND = 0.98
#: after a chunk of more airborne samples than this, the recent samples older than their window are dropped
RECENT_FORGET_ROWS = 4096
#: explanations kept per flight (every episode start is explained up to this many)
MAX_EXPLANATIONS = 50


class RecentSamples:
    """The airborne samples of the last `keep_s` seconds as arrays: times `t`, whether `scored`, the row
    `vectors` (the angles, the normalised commands, then every scored stage's variables), the detection
    `ratio` and the `motor_ratio`. What a reader at time ``now`` sees is the samples from ``now - keep_s``
    to ``now`` (`visible`): a chunk is added at once, and a sample read at a time within it sees none after it."""

    def __init__(self, keep_s: float, n_motors: int, dt: float):
        self.keep_s, self.n_motors, self.dt = keep_s, n_motors, dt
        self.t = np.empty(0)
        self.scored = np.empty(0, dtype=bool)
        self.ratio, self.motor_ratio = np.empty(0), np.empty(0)
        self.vectors = None
        #: rows held (at the start of the buffers), in an array: the single-row path counts them in its buffer
        self.held = np.zeros(1, dtype=np.int64)

    @property
    def _n(self) -> int:
        return int(self.held[0])

    @_n.setter
    def _n(self, value: int) -> None:
        self.held[0] = value

    def add(self, t, scored, vectors, ratio, motor_ratio, columns=None, since: float | None = None) -> None:
        """Add a chunk of samples (arrays, in time order); forget those no later reader can see. `vectors` holds
        the samples' row vectors, or with `columns` they are those columns of its first rows (taken from it
        straight into the buffers: a long chunk's vectors are not copied twice). `since`: no reader reads before
        this time, so the chunk's samples older than its window are not added (`forget` would drop them)."""
        k0 = 0 if since is None else int(np.searchsorted(t, since - self.keep_s, side="left"))
        if k0:
            t, scored, ratio, motor_ratio = t[k0:], scored[k0:], ratio[k0:], motor_ratio[k0:]
            vectors = vectors[k0:] if columns is None else vectors[k0:len(t) + k0]
        k = len(t)
        if k == 0:
            return
        if self.vectors is None:  # room for what a reader may see twice over: compacted in place, never grown live
            size = max(2 * (int(self.keep_s / self.dt) + 2), 64)
            width = np.shape(vectors)[1] if columns is None else len(columns)
            self.t, self.ratio, self.motor_ratio = np.empty(size), np.empty(size), np.empty(size)
            self.scored, self.vectors = np.empty(size, dtype=bool), np.empty((size, width))
        held = self._n
        keep = int(np.searchsorted(self.t[:held], t[0] - self.keep_s, side="left")) if held else 0
        if held + k > self.t.size:  # compact the buffers: in place when they have room, else into larger ones
            size = max(2 * (held - keep + k), 64)
            for name in ("t", "scored", "ratio", "motor_ratio", "vectors"):
                old = getattr(self, name)
                new = old if size <= old.shape[0] else np.empty((size, *old.shape[1:]), dtype=old.dtype)
                new[:held - keep] = old[keep:held]
                setattr(self, name, new)
            held -= keep
        self.t[held:held + k] = t
        self.scored[held:held + k] = scored
        if columns is None:
            self.vectors[held:held + k] = vectors
        else:
            np.take(vectors[:k], columns, axis=1, out=self.vectors[held:held + k], mode="clip")
        self.ratio[held:held + k] = ratio
        self.motor_ratio[held:held + k] = motor_ratio
        self._n = held + k

    def forget(self, now: float) -> None:
        """Drop the samples no reader at `now` or later can see (after a long chunk: memory held to `keep_s`)."""
        held = self._n
        keep = int(np.searchsorted(self.t[:held], now - self.keep_s, side="left"))
        if keep:
            for name in ("t", "scored", "ratio", "motor_ratio", "vectors"):
                old = getattr(self, name)
                setattr(self, name, old[keep:held].copy())
            self._n = held - keep

    def visible(self, now: float) -> slice:
        """The rows a reader at time `now` sees: from ``now - keep_s`` to `now`."""
        t = self.t[:self._n]
        return slice(int(np.searchsorted(t, now - self.keep_s, side="left")), int(np.searchsorted(t, now, side="right")))

    def pinned(self, t: float, now: float | None = None) -> dict:
        """Motor -> seconds at its maximum command within `SATURATION_WINDOW_S` before `t` (among the samples
        seen at `now`, default `t`)."""
        m = self.n_motors
        rows = self.visible(t if now is None else now)
        tt = self.t[rows]  # (in time order: the samples near `t` are one run of them)
        a = rows.start + int(np.searchsorted(tt, t - SATURATION_WINDOW_S - 1e-9, side="left"))
        b = rows.start + int(np.searchsorted(tt, t + 1e-9, side="right"))
        out = {}
        if b <= a:
            return out
        counts = np.count_nonzero(self.vectors[a:b, 3:3 + m] >= SATURATED_COMMAND, axis=0)
        for j in range(m):
            k = int(counts[j])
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

    def next_due(self) -> float | None:
        """When the earliest pending episode's window has passed (None: none pending)."""
        return min((b for _, _, b in self._pending), default=None)

    def first_read(self, first: float, last: float, event) -> float:
        """The earliest time the recent samples are read at over a chunk of samples from `first` to `last` s whose
        first rule event is at `event` (None: none): every sample's while an explanation is being computed, else
        the first event's, the earliest pending window's end, or after the chunk (`last`)."""
        if self.waiting:
            return first
        due = self.next_due()
        return min(last, event if event is not None else last, max(due, first) if due is not None else last)

    @property
    def waiting(self) -> bool:
        """Whether an explanation is being computed (its event comes with the first `due` after it is ready)."""
        return bool(self._handles)

    def due(self, t: float, final: bool = False) -> list[ScorerEvent]:
        """Explain the episodes whose window has passed at `t` (every one with `final`); returns the events
        of the explanations that are ready."""
        if not self._pending and not self._handles:  # nothing waits (most samples): no work on the sample path
            return []
        still = []
        r = self.recent
        for ep, a, b in self._pending:
            if final or t >= b:
                rows = r.visible(t)
                tt = r.t[rows]
                sel = (tt >= a - 1e-9) & (tt <= b + 1e-9) & r.scored[rows]
                if ep.rule in self.mean_limits:
                    # a mean rule explains the samples that raised its mean (those over its limit)
                    value = (r.ratio if ep.rule == "slow" else r.motor_ratio)[rows]
                    over = sel & (value > self.mean_limits[ep.rule])
                    sel = over if over.any() else sel
                if not sel.any():
                    sel = np.zeros(tt.size, dtype=bool)
                    sel[np.flatnonzero(tt <= b + 1e-9)[-1:]] = True
                handle = self._submit(explain, self.fdd, self.stages, tt[sel], r.vectors[rows][sel], r.n_motors, ep.rule,
                                      r.pinned(ep.start_s, t))
                self._handles.append((ep, handle))
            else:
                still.append((ep, a, b))
        self._pending = still
        return self.collect()

    def _submit(self, fn, *args):
        if self._explain_now is None:  # at once, on the caller's thread: no pauses for another
            return _Done(fn(*args, pause=None))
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
