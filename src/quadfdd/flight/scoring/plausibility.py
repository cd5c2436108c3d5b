"""Signals no flying multirotor produces: the plausibility check of the causal scorer, offline and live.

A hovering vehicle's attitude estimate and gyro always move (noise, vibration, the loop's corrections)
and its controller always spreads its motor commands; what a failing sensor or a broken logger writes
does not. While the vehicle is airborne (the scorer's gate: armed, not landed, above the minimum
throttle) and the rows are measured (not repaired by the reader), the check finds:

- **frozen attitude** or **frozen rates**: all three angles (or all three body rates) exactly unchanged
  for `FROZEN_S` seconds and at least `FROZEN_SAMPLES` samples (all exactly zero is a case of it);
- **identical commands**: every motor's command exactly equal to the others' for `FROZEN_S`;
- **a motor at its minimum** (command at most `PINNED_LOW`) for `PINNED_S` while the vehicle stays in
  the air: the commands and the motion contradict each other (a vehicle that loses a motor's thrust
  falls or tilts, and its controller raises that motor, not lowers it);
- **a motor at its maximum** (at least `PINNED_HIGH`) for `PINNED_S` while the vehicle hovers on: the
  motor does not deliver what it is commanded (a failing motor or propeller), or the log is wrong.

Each finding is an `Episode` of the rule ``plausibility`` whose explanation says what was seen; the
verdict (`quadfdd.flight.scoring.judge.judge`) puts it first: a sensor or logging fault (no motor named) for
the first three kinds and the contradiction, the motor for one pinned at its maximum. The state carries
across calls, so a log fed at once and sample by sample finds the same.
"""

from __future__ import annotations

import numpy as np

from quadfdd.flight.scoring.verdict import Episode

#: a signal unchanged this long (s) and for at least FROZEN_SAMPLES samples is frozen
FROZEN_S = 2.0
FROZEN_SAMPLES = 5
#: a motor command at most PINNED_LOW or at least PINNED_HIGH (normalised 0..1) this long (s) is pinned
PINNED_S = 3.0
PINNED_LOW, PINNED_HIGH = 0.02, 0.98
#: a step between samples longer than this many sample periods starts the runs afresh (a gap, the ground)
GAP_PERIODS = 2.5
#: calls of at most this many samples (live: one) run in plain Python, longer ones in numpy; the same runs
ONE_BY_ONE = 8

SENSOR = "sensor or logging"
KINDS = {  # kind -> (what is said, the component type named, the channels)
    "frozen attitude": ("the attitude estimate (psi, theta, phi) is frozen", SENSOR, ["yaw", "pitch", "roll"]),
    "frozen rates": ("the body rates (r, q, p) are frozen", SENSOR, ["yaw", "pitch", "roll"]),
    "identical commands": ("every motor's command is exactly the same", SENSOR, []),
    "motor at minimum": ("is at its minimum command while the vehicle stays in the air: the commands and the "
                         "motion contradict each other", SENSOR, []),
    "motor at maximum": ("is pinned at its maximum command while the vehicle hovers on: it does not deliver "
                         "what it is commanded (a failing motor or propeller), or the log is wrong", "motor", []),
}


class _Run:
    """One signal's current run across calls: its start time and its samples so far."""

    __slots__ = ("start", "count", "last")

    def __init__(self):
        self.start, self.count, self.last = None, 0, None

    def advance(self, t: np.ndarray, active: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(start time, samples) of the run each sample belongs to; `active` False: in none; `starts`:
        the sample begins a new run (the run carried from the last call goes on otherwise)."""
        n = t.size
        idx = np.arange(n)
        prev_active = np.concatenate([[self.start is not None], active[:-1]])
        begins = active & (starts | ~prev_active)
        begin = np.maximum.accumulate(np.where(begins, idx, -1))  # the run's first sample, in this call
        carried = begin < 0  # the run carried from the last call goes on
        begin_t = np.where(carried, np.nan if self.start is None else self.start, t[np.maximum(begin, 0)])
        count = np.where(active, np.where(carried, self.count + idx + 1, idx - begin + 1), 0)
        if n:
            if active[-1]:
                self.start, self.count = float(begin_t[-1]), int(count[-1])
            else:
                self.start, self.count = None, 0
        return begin_t, count

    def step(self, t: float, active: bool, starts: bool) -> tuple[float, int]:
        """`advance` of one sample, in plain Python (a live sample: numpy's call overhead would dominate)."""
        if not active:
            self.start, self.count = None, 0
            return float("nan"), 0
        if starts or self.start is None:
            self.start, self.count = t, 0
        self.count += 1
        return self.start, self.count


class SignalCheck:
    """The plausibility check of one flight (see the module docstring).

    Parameters
    ----------
    n_motors : int
    dt : float
        The sample period (s) of the model's rate.
    motor_names : sequence of str
    """

    def __init__(self, n_motors: int, dt: float, motor_names):
        self.n_motors, self.dt, self.motor_names = int(n_motors), float(dt), list(motor_names)
        self.findings: list[Episode] = []
        self._found: set = set()
        self._runs: dict = {}  # signal -> _Run
        self._last = {}  # signal -> its last row of values (for "unchanged")
        self._last_t = None

    def reset(self) -> None:
        """A new airborne segment: every run starts afresh."""
        self._runs.clear()
        self._last.clear()
        self._last_t = None

    def update(self, t, angles, rates, commands, measured) -> list[Episode]:
        """Check the next airborne samples: times `t` (n,), raw angles (n, 3), body rates (n, 3) or None,
        commands (n, n_motors) normalised, `measured` (n,) False for rows the reader repaired. Returns
        the new findings (each found once per flight)."""
        t = np.asarray(t, dtype=float)
        n = t.size
        if n == 0:
            return []
        if n <= ONE_BY_ONE:
            new = [f for i in range(n) for f in self._one(float(t[i]), angles[i], None if rates is None else rates[i],
                                                          commands[i], bool(measured[i]))]
            self.findings += new
            return new
        measured = np.asarray(measured, dtype=bool)
        prev_t = np.concatenate([[np.nan if self._last_t is None else self._last_t], t[:-1]])
        fresh = ~(t - prev_t <= GAP_PERIODS * self.dt)  # after a gap (or the first sample): runs start anew
        self._last_t = float(t[-1])
        u = np.asarray(commands, dtype=float)
        held = {"frozen attitude": np.asarray(angles, dtype=float)}
        if rates is not None:
            held["frozen rates"] = np.asarray(rates, dtype=float)
        flags = {"identical commands": np.ptp(u, axis=1) == 0.0 if u.shape[1] > 1 else np.zeros(n, dtype=bool)}
        for j in range(self.n_motors):
            flags[("motor at minimum", j + 1)] = u[:, j] <= PINNED_LOW
            flags[("motor at maximum", j + 1)] = u[:, j] >= PINNED_HIGH
        new = []
        for key, x in held.items():
            last = self._last.get(key)
            before = np.vstack([x[:1] * np.nan if last is None else last[None, :], x[:-1]])
            changed = ~np.all(x == before, axis=1)
            self._last[key] = x[-1].copy()
            new += self._check(key, t, measured & np.all(np.isfinite(x), axis=1), fresh | changed, FROZEN_S)
        for key, active in flags.items():
            new += self._check(key, t, measured & active, fresh, PINNED_S if isinstance(key, tuple) else FROZEN_S)
        new.sort(key=lambda e: e.confirmed_s)  # as found sample by sample: in the order they were confirmed
        self.findings += new
        return new

    def key(self, index: int):
        """The signal of `index` in the compiled check's order (`quadfdd.flight.scoring.loops.sample_core`): frozen
        attitude, frozen rates, identical commands, then each motor at its minimum and at its maximum."""
        if index < 3:
            return ("frozen attitude", "frozen rates", "identical commands")[index]
        return ("motor at minimum" if (index - 3) % 2 == 0 else "motor at maximum", (index - 3) // 2 + 1)

    def found(self, signals) -> list[Episode]:
        """The findings of the compiled check: (signal index, its run's start, the time it was found), in order."""
        new = []
        for index, start, t in signals:
            key = self.key(index)
            self._found.add(key)
            new.append(self._episode(key, key[0] if isinstance(key, tuple) else key, start, t))
        self.findings += new
        return new

    def _one(self, t: float, angles, rates, commands, measured: bool) -> list[Episode]:
        """`update` of one sample, with the same runs and findings, in plain Python."""
        fresh = self._last_t is None or not (t - self._last_t <= GAP_PERIODS * self.dt)
        self._last_t = t
        u = [float(v) for v in commands]
        held = {"frozen attitude": tuple(float(v) for v in angles)}
        if rates is not None:
            held["frozen rates"] = tuple(float(v) for v in rates)
        flags = {"identical commands": len(u) > 1 and max(u) == min(u)}
        for j in range(self.n_motors):
            flags[("motor at minimum", j + 1)] = u[j] <= PINNED_LOW
            flags[("motor at maximum", j + 1)] = u[j] >= PINNED_HIGH
        new = []
        for key, row in held.items():
            last = self._last.get(key)
            changed = last is None or tuple(last) != row
            self._last[key] = np.asarray(row)
            finite = all(v == v and abs(v) != float("inf") for v in row)
            new += self._check_one(key, t, measured and finite, fresh or changed, FROZEN_S)
        for key, active in flags.items():
            new += self._check_one(key, t, measured and bool(active), fresh,
                                   PINNED_S if isinstance(key, tuple) else FROZEN_S)
        return new

    def _check_one(self, key, t: float, active: bool, starts: bool, need: float) -> list[Episode]:
        start, count = self._runs.setdefault(key, _Run()).step(t, active, starts)
        if key in self._found or not active or count < FROZEN_SAMPLES or t - start < need - 1e-9:
            return []
        self._found.add(key)
        return [self._episode(key, key[0] if isinstance(key, tuple) else key, start, t)]

    def _check(self, key, t, active, starts, need: float) -> list[Episode]:
        run = self._runs.setdefault(key, _Run())
        begin_t, count = run.advance(t, active, starts)
        if key in self._found:
            return []
        long = np.flatnonzero(active & (count >= FROZEN_SAMPLES) & (t - begin_t >= need - 1e-9))
        if not long.size:
            return []
        self._found.add(key)
        i = int(long[0])
        kind = key[0] if isinstance(key, tuple) else key
        return [self._episode(key, kind, float(begin_t[i]), float(t[i]))]

    def _episode(self, key, kind: str, start: float, t: float) -> Episode:
        what, component_type, channels = KINDS[kind]
        motor = key[1] if isinstance(key, tuple) else None
        if motor is not None:
            what = f"motor {motor} ({self.motor_names[motor - 1]}) {what}"
        named = [motor] if component_type == "motor" else []
        text = f"plausibility: {what}, from {start:.2f} s for {t - start:.1f} s"
        if component_type == SENSOR:
            text += " (a sensor or logging fault, not a motor's)"
        verdict = f"motor {motor} pinned at its maximum" if component_type == "motor" else f"implausible signals: {kind}"
        explanation = {"verdict": verdict, "channels": channels,
                       "component_type": component_type, "components": named,
                       "component_names": [f"{self.motor_names[m - 1]} motor ({m})" for m in named],
                       "evidence": [text], "kind": kind}
        return Episode("plausibility", start, t, stop_s=t, peak=0.0, explanation=explanation)
