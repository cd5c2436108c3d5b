"""One causal scorer of a flight: the same object scores a recorded log (`quadfdd log`) and a live
stream (`quadfdd live`).

`FlightScorer.update` takes the samples of a flight in time order, any number at a time (a whole log,
or one sample as it arrives), as a mapping of column name -> 1-D array. Everything it decides at a
sample depends on that sample and the ones before it alone, and every recursion carries its state
across calls, so a log fed at once and the same log fed sample by sample give the same alarms, the
same explanations and the same verdict. At each sample:

1. **Usable and airborne.** A sample with a non-finite value the model reads is skipped (counted); so
   is one while disarmed, landed or below the model's minimum throttle. Leaving the air ends a
   segment: the next airborne sample starts the filters (heading, effectiveness) afresh, and the
   first ``skip_start`` seconds of a segment (the take-off transient) are not scored.
2. **Loss of control.** An attitude error (pitch or roll, as the model monitors it) beyond
   `LOSS_OF_CONTROL_DEG` is a fault of its own kind, whatever the statistics say: the channel is the
   axis that left, the motors those pinned at their maximum in the second before; nothing after it is
   scored.
3. **Operating envelope** (`Envelope`). The flight condition (the motors' median command, the commanded
   tilt) must lie within what the healthy training flight covered. Rows outside it (a take-off climb, a
   landing descent, another manoeuvre) and rows the log reader repaired (column ``repaired``) are not
   scored; the verdict is ``inconclusive`` when most of the flight is outside (`MAX_OUTSIDE_SHARE`) or
   repaired (`MAX_REPAIRED_SHARE`).
4. **Rules**, each at its own calibrated share of the budget (`DoubleGranularityFDD.calibration_`):
   the fast rule (the detection stage over its scaled limits for `persistence` scored samples), the
   slow rule (the mean over the last `slow_s` s of the detection ratio over its limit), and the motor
   rule (the motor stage, trim or effectiveness, over its scaled limits for `persistence` samples).
5. **Explanation.** When an alarm episode starts, the contributions explain the samples from its
   start to `explain_s` later (the slow rule: the `slow_s` s that raised the mean), through the
   pipeline's coarse and fine verdicts (`explain`); live, that runs off the sample path.

`close` ends the flight and gives its verdict (`FlightScorer.verdict`): `fault` (loss of control, or any alarm episode; the first episode
names channel and motors), `no fault`, or `inconclusive` with the reason (budget not calibrated,
flight outside the envelope, data mostly repaired).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from quadfdd import schema
from quadfdd.diagnosis.envelope import Envelope, Settling, condition  # noqa: F401  (the scorer's names)
from quadfdd.diagnosis.explain import SATURATION_WINDOW_S, explain
from quadfdd.diagnosis.isolation import limit_ratios
from quadfdd.diagnosis.rules import Episode, MeanRule, PersistenceRule, ScorerEvent
from quadfdd.errors import QuadfddError
from quadfdd.estimator import check_is_fitted

#: loss of control: a pitch or roll attitude error beyond this (deg)
LOSS_OF_CONTROL_DEG = 30.0
#: a normalised motor command at or above this counts as pinned at its maximum
SATURATED_COMMAND = 0.98
#: the verdict is inconclusive when more than this share of the airborne samples lies outside the envelope
MAX_OUTSIDE_SHARE = 0.5
#: ... or more than this share of them was repaired by the log reader
MAX_REPAIRED_SHARE = 0.5
#: explanations kept per flight (every episode start is explained up to this many)
MAX_EXPLANATIONS = 50
RULES = ("fast", "slow", "motor", "loss of control")


class FlightScorer:
    """The causal scorer of one flight with a fitted `FlightFDD` (module docstring).

    Parameters
    ----------
    model : FlightFDD
    keep_series : bool
        Keep every scored sample's statistics (for the report's charts); a live stream keeps counts only.
    explain_now : callable, optional
        How an explanation is computed: ``explain_now(function, *args)`` returning a handle whose
        ``result()`` gives the explanation (default: at once). A live monitor passes a worker thread's
        ``submit``, so that no sample waits for one.

    Attributes
    ----------
    events : list of ScorerEvent
        Every event so far (`update` and `close` return the ones they caused).
    counts : dict str -> int
        Samples seen, skipped (and why) and scored.
    verdict : dict or None
        The flight's verdict, set by `close`: status, reason, first alarm and rule, episodes, the first
        episode's explanation (channels, components, evidence), counts and shares.
    """

    def __init__(self, model, keep_series: bool = True, explain_now=None, source: str = "the flight"):
        check_is_fitted(model)
        self.source = source
        self.model, self.fdd = model, model.fdd_
        self.keep_series = keep_series
        self._explain_now = explain_now
        fdd = self.fdd
        self.n_motors = model.airframe_.n_motors
        self.dt = 1.0 / model.rate_hz_
        self.k = fdd.alarm.persistence
        cal = fdd.calibration_ or {}
        self.calibrated = cal.get("scale") is not None
        self.fast_scale = float(cal.get("scale") or 1.0)
        self.slow_limit = cal.get("slow_limit")
        self.motor_scale = cal.get("motor_scale")
        self.slow_s = cal.get("slow_s")
        self.det = fdd.monitors_["detection"]
        # the fitted detection limits hold the fast scale: the rules work on the α-limits' ratio
        self._det_limits = (self.det.t2_limit_ / self.fast_scale, self.det.spe_limit_ / self.fast_scale)
        self.stages = [s for s in ("detection", "coarse", "motor") if s in fdd.monitors_]
        self.envelope = model.envelope_
        self.min_throttle = (model.segment or {}).get("min_throttle", _threshold("MIN_THROTTLE"))
        # the take-off transient: the first seconds of every airborne segment are not scored
        self.settle_s = float((model.segment or {}).get("skip_start", _threshold("SKIP_START")))
        self.used = model.angles_used_
        self._volts = schema.voltages(self.n_motors)
        sec = fdd.secondary_  # the rates its torques read, and the body rates of its effectiveness model
        rates = [*(sec.rates_ or []), *(schema.BODY_RATES if sec.effectiveness_ is not None else [])]
        self._need = [schema.TIME, *schema.ANGLES, *dict.fromkeys(rates), *self._volts]
        self._refs = [r for a, r in zip(schema.ANGLES, schema.REFS) if self.used[a] == "error"]
        self._rules = {"fast": PersistenceRule("fast", self.k, self.dt)}
        self._means = {}
        if self.slow_limit is not None and self.slow_s is not None:
            self._means["slow"] = MeanRule(float(self.slow_s), float(self.slow_limit), self.dt)
        if "motor" in fdd.monitors_ and self.motor_scale is not None and self.slow_s is not None:
            self._means["motor"] = MeanRule(float(self.slow_s), float(self.motor_scale), self.dt)
        self.episodes: list[Episode] = []
        self.events: list[ScorerEvent] = []
        self.loss_of_control: dict | None = None
        self.counts = {"seen": 0, "unusable": 0, "no_setpoint": 0, "grounded": 0, "airborne": 0, "settling": 0,
                       "outside": 0, "repaired": 0, "scored": 0}
        self._segment = None  # the filters of the current airborne segment
        # recent airborne samples for explanations: (t, scored, row vector, detection ratio, motor ratio)
        self._buffer = deque()
        self._keep_s = (self.slow_s or 0.0) + max(fdd.namer.explain_s or 0.0, self.dt) + SATURATION_WINDOW_S + 2 * self.dt
        self._pending: list = []  # (episode, its window's first and last time) not yet explained
        self._handles: list = []  # (episode, its explanation being computed)
        self.series = {k: [] for k in ("t", "ratio", "slow", "motor_ratio", "motor_x")}
        self.series.update({f"{s}_{q}": [] for s in self.stages for q in ("t2", "spe")})
        self.first_t = self.last_t = None
        self.verdict: dict | None = None  # set by `close`

    # ------------------------------------------------------------------------------- feeding
    def update(self, cols) -> list[ScorerEvent]:
        """Score the next samples (a mapping of column -> 1-D array, in time order); returns the events."""
        if self.verdict is not None:
            raise QuadfddError(f"the scorer of {self.source} is closed: score another flight with a new scorer")
        t = np.atleast_1d(np.asarray(cols[schema.TIME], dtype=float))
        n = len(t)
        if n == 0:
            return []
        cols = {k: np.atleast_1d(np.asarray(v)) for k, v in cols.items()}
        missing = [c for c in self._need if c not in cols]
        if missing:
            raise QuadfddError(f"the samples lack the column(s) {', '.join(missing)} the model reads")
        self.counts["seen"] += n
        before = len(self.events)
        usable = np.ones(n, dtype=bool)
        for c in self._need + ([schema.BATTERY_V] if schema.BATTERY_V in cols else []):
            usable &= np.isfinite(np.asarray(cols[c], dtype=float))
        has_ref = np.ones(n, dtype=bool)
        for r in self._refs:
            has_ref &= np.isfinite(np.asarray(cols[r], dtype=float)) if r in cols else np.zeros(n, dtype=bool)
        throttle, tilt = condition(cols, self.n_motors)
        bat = np.asarray(cols[schema.BATTERY_V], dtype=float) if schema.BATTERY_V in cols else None
        airborne = (throttle / np.maximum(bat, 1e-9) if bat is not None else throttle) >= self.min_throttle
        # a flag the source does not know (None, NaN) neither grounds nor disarms the vehicle
        if schema.ARMED in cols:
            airborne &= ~_is(cols[schema.ARMED], False)
        if schema.LANDED in cols:
            airborne &= ~_is(cols[schema.LANDED], True)
        repaired = np.asarray(cols["repaired"]).astype(bool) if "repaired" in cols else np.zeros(n, dtype=bool)
        good = usable & has_ref
        self.counts["unusable"] += int(np.sum(~usable))
        self.counts["no_setpoint"] += int(np.sum(usable & ~has_ref))
        self.counts["grounded"] += int(np.sum(good & ~airborne))
        # maximal slices of rows of one kind: the airborne ones are scored in one vectorised pass
        kind = np.where(good & airborne, 1, np.where(good, 0, -1))
        edges = np.flatnonzero(np.diff(kind)) + 1
        for a, b in zip(np.concatenate([[0], edges]), np.concatenate([edges, [n]])):
            if kind[a] == 1:
                self._airborne(cols, slice(a, b), throttle[a:b], tilt[a:b], repaired[a:b])
            elif kind[a] == 0:
                self._segment = None  # on the ground: the next airborne sample starts afresh
        return self.events[before:]

    def _airborne(self, cols, rows: slice, throttle, tilt, repaired):
        if self.loss_of_control is not None:
            return  # nothing after a loss of control is scored
        chunk = {k: v[rows] for k, v in cols.items()}
        t = chunk[schema.TIME].astype(float)
        if self._segment is None:
            self._segment = self.model._stream()
            self._settle = Settling(self.settle_s)
        seg = self._segment
        reached = self.envelope.reached(throttle) if self.envelope is not None else np.ones(len(t), dtype=bool)
        angles, x = seg.update(chunk)
        n = len(t)
        inside = self.envelope.inside(throttle, tilt) if self.envelope is not None else np.ones(n, dtype=bool)
        stats = {s: self.fdd.monitors_[s].statistics(x[s]) for s in self.stages}
        det_ratio = np.maximum(stats["detection"][0] / self._det_limits[0],
                               stats["detection"][1] / self._det_limits[1] if self._det_limits[1] > 0 else 0.0)
        motor_ratio = None
        if "motor" in stats:
            motor_ratio = np.maximum(*limit_ratios(self.fdd.monitors_["motor"], *stats["motor"]))
        bat = chunk.get(schema.BATTERY_V)
        v = np.column_stack([chunk[c] for c in self._volts]).astype(float)
        command = v / np.maximum(bat[:, None], 1e-9) if bat is not None else np.full_like(v, np.nan)
        vectors = np.column_stack([angles, command] + [x[s] for s in self.stages])
        lost = np.abs(angles[:, 1:]).max(axis=1) > math.radians(LOSS_OF_CONTROL_DEG)
        for i in range(n):
            ti = float(t[i])
            self.counts["airborne"] += 1
            if self.first_t is None:
                self.first_t = ti
            self.last_t = ti
            settling = self._settle.step(ti, bool(reached[i]))
            scored = bool(inside[i] and not repaired[i] and not settling)
            self._buffer.append((ti, scored, vectors[i], float(det_ratio[i]),
                                 float(motor_ratio[i]) if motor_ratio is not None else float("nan")))
            while self._buffer and self._buffer[0][0] < ti - self._keep_s:
                self._buffer.popleft()
            if lost[i]:
                self._lose_control(ti, angles[i])
                return
            self._due(ti)
            if settling:
                self.counts["settling"] += 1
            elif repaired[i]:
                self.counts["repaired"] += 1
            elif not inside[i]:
                self.counts["outside"] += 1
            if not scored:
                continue
            self.counts["scored"] += 1
            r = float(det_ratio[i])
            # the slow mean takes each ratio at most at the fast limit: what is over it is the fast rule's to judge
            slow = self._mean_step("slow", ti, min(r, self.fast_scale))
            self._rule_step("fast", ti, r / self.fast_scale)
            if motor_ratio is not None:
                self._mean_step("motor", ti, float(motor_ratio[i]))
            if self.keep_series:
                s_ = self.series
                s_["t"].append(ti)
                s_["ratio"].append(r)
                s_["slow"].append(slow)
                s_["motor_ratio"].append(float(motor_ratio[i]) if motor_ratio is not None else float("nan"))
                for s in self.stages:
                    s_[f"{s}_t2"].append(float(stats[s][0][i]))
                    s_[f"{s}_spe"].append(float(stats[s][1][i]))
                if "motor" in x:
                    s_["motor_x"].append(x["motor"][i].copy())

    def _mean_step(self, name: str, t: float, r: float) -> float:
        """A trailing-mean rule (the slow rule on the detection ratio, the motor rule on the motor stage's)."""
        rule = self._means.get(name)
        if rule is None:
            return float("nan")
        mean = rule.step(t, r)
        if mean is None:
            return float("nan")
        stage = "detection" if name == "slow" else "motor"
        if mean > rule.limit and rule.open is None:
            # the episode starts when the mean passes its limit (the window before it is what it explains)
            rule.open = Episode(name, t, t, peak=mean / rule.limit)
            self._start(rule.open, f"the {rule.window_s:g} s mean of the {stage} statistic is {mean:.2f} x its 99 % "
                                   f"limits (its own limit {rule.limit:.2f})", window_start=t - rule.window_s,
                        window_end=t)
        elif rule.open is not None:
            if mean > rule.limit:
                rule.open.peak = max(rule.open.peak, mean / rule.limit)
            else:
                rule.open.stop_s = t
                self.events.append(ScorerEvent("clear", t, stage, f"the {stage} mean is back under its limit",
                                               {"rule": name}))
                rule.open = None
        return mean

    def _rule_step(self, name: str, t: float, value: float):
        rule = self._rules[name]
        what = rule.step(t, value)
        stage = "detection" if name == "fast" else "motor"
        if what == "alarm":
            ep = rule.open
            end = ep.start_s + (max(1, round((self.fdd.namer.explain_s or self.dt) / self.dt)) - 0.5) * self.dt
            self._start(ep, f"{stage} over its calibrated limit for {rule.k} samples ({value:.1f} x limit)",
                        window_start=ep.start_s, window_end=end)
        elif what == "clear":
            self.events.append(ScorerEvent("clear", t, stage, f"{stage} back inside its limits for {rule.k} samples",
                                           {"rule": name}))
            rule.open = None

    def _start(self, ep: Episode, message: str, window_start: float, window_end: float):
        self.episodes.append(ep)
        stage = {"fast": "detection", "slow": "detection", "motor": "motor"}[ep.rule]
        self.events.append(ScorerEvent("alarm", ep.confirmed_s, stage, message,
                                       {"rule": ep.rule, "start_s": ep.start_s}))
        if len(self._pending) + sum(1 for e in self.episodes if e.explanation is not None) < MAX_EXPLANATIONS:
            self._pending.append((ep, window_start, window_end))
            self._due(ep.confirmed_s)

    def _due(self, t: float, final: bool = False):
        """Explain the episodes whose window has passed (every one at the end)."""
        still = []
        for ep, a, b in self._pending:
            if final or t >= b:
                rows = [r for r in self._buffer if a - 1e-9 <= r[0] <= b + 1e-9 and r[1]]
                if ep.rule in self._means:
                    # a mean rule explains the samples that raised its mean (those over its limit)
                    col, limit = (3 if ep.rule == "slow" else 4), self._means[ep.rule].limit
                    rows = [r for r in rows if r[col] > limit] or rows
                if not rows:
                    rows = [r for r in self._buffer if r[0] <= b + 1e-9][-1:]
                tt = np.array([r[0] for r in rows])
                vec = np.vstack([r[2] for r in rows])
                sat = self._pinned(ep.start_s)
                handle = self._submit(explain, self.fdd, self.stages, tt, vec, self.n_motors, ep.rule, sat)
                self._handles.append((ep, handle))
            else:
                still.append((ep, a, b))
        self._pending = still
        self._collect()

    def _submit(self, fn, *args):
        if self._explain_now is None:
            return _Done(fn(*args))
        return self._explain_now(fn, *args)

    def _collect(self, wait: bool = False):
        """Attach the explanations that are ready (all of them with `wait`)."""
        left = []
        for ep, handle in self._handles:
            if wait or handle.done():
                ep.explanation = handle.result()
                self.events.append(ScorerEvent("explanation", ep.confirmed_s, "fine", ep.explanation["verdict"],
                                               {"rule": ep.rule, "start_s": ep.start_s,
                                                **{k: ep.explanation[k] for k in
                                                   ("channels", "component_type", "components", "component_names")}}))
            else:
                left.append((ep, handle))
        self._handles = left

    def _pinned(self, t: float) -> dict:
        """Motor -> seconds at its maximum command within `SATURATION_WINDOW_S` before `t`."""
        m = self.n_motors
        out = {}
        rows = [r[2][3:3 + m] for r in self._buffer if t - SATURATION_WINDOW_S - 1e-9 <= r[0] <= t + 1e-9]
        if not rows:
            return out
        cmd = np.vstack(rows)
        for j in range(m):
            k = int(np.sum(cmd[:, j] >= SATURATED_COMMAND))
            if k:
                out[j + 1] = round(k * self.dt, 6)
        return out

    def _lose_control(self, t: float, angles):
        deg = np.degrees(np.abs(np.asarray(angles, dtype=float)))
        channel = "pitch" if deg[1] >= deg[2] else "roll"
        pinned = self._pinned(t)
        motors = sorted(pinned, key=lambda j: -pinned[j])[:1] if pinned else []
        names = self.model.airframe_.motor_names
        self.loss_of_control = {"t": t, "channel": channel, "error_deg": [float(d) for d in deg],
                                "pinned": pinned, "components": motors,
                                "component_names": [f"{names[j - 1]} motor ({j})" for j in motors]}
        for rule in [*self._rules.values(), *self._means.values()]:
            if rule.open is not None:
                rule.open.stop_s = t
        ep = Episode("loss of control", t, t, stop_s=t, peak=float(max(deg[1], deg[2])) / LOSS_OF_CONTROL_DEG)
        ep.explanation = {"verdict": f"loss of control ({channel} error {max(deg[1], deg[2]):.0f} deg)",
                          "channels": [channel], "component_type": "motor" if motors else "none",
                          "components": motors, "component_names": self.loss_of_control["component_names"],
                          "evidence": [f"loss of control at {t:.2f} s: the {channel} error reached "
                                       f"{max(deg[1], deg[2]):.1f} deg (over {LOSS_OF_CONTROL_DEG:g})"]
                          + ([f"saturation: motor {j} at its maximum command for {s:.2f} s in the "
                              f"{SATURATION_WINDOW_S:g} s before" for j, s in sorted(pinned.items())] if pinned
                             else ["no motor was pinned at its maximum before it"])}
        self.episodes.append(ep)
        self.events.append(ScorerEvent("loss of control", t, "detection", ep.explanation["verdict"],
                                       {"rule": "loss of control", "channels": [channel], "components": motors}))

    # -------------------------------------------------------------------------------- verdict
    def close(self) -> list[ScorerEvent]:
        """End the flight: explain what is still pending and set `verdict`; returns the events this caused
        (none when already closed)."""
        if self.verdict is not None:
            return []
        before = len(self.events)
        self.verdict = self._verdict()
        return self.events[before:]

    def _verdict(self) -> dict:
        """The flight's verdict: status, reason, the first episode's explanation, counts and shares."""
        self._due(self.last_t if self.last_t is not None else 0.0, final=True)
        self._collect(wait=True)
        c = self.counts
        cal = self.fdd.calibration_ or {}
        # the earliest episode leads; at the same time the fast rule (the fault's first effect) before the others
        order = {"loss of control": 0, "fast": 1, "motor": 2, "slow": 3}
        first = min(self.episodes, key=lambda e: (e.start_s, order[e.rule])) if self.episodes else None
        airborne = max(c["airborne"] - c["settling"], 1)
        outside_share, repaired_share = c["outside"] / airborne, c["repaired"] / airborne
        status, reason = "no fault", ""
        if self.loss_of_control is not None:
            status = "fault"
        elif c["airborne"] == 0:
            status, reason = "inconclusive", "no airborne sample to score (disarmed, landed or below the minimum throttle)"
        elif not self.calibrated and cal.get("status") == "inconclusive":
            status, reason = "inconclusive", f"the false-alarm budget cannot be calibrated: {cal.get('reason', '')}"
        elif repaired_share > MAX_REPAIRED_SHARE:
            status, reason = "inconclusive", (f"{100 * repaired_share:.0f} % of the airborne samples were repaired by the "
                                              "log reader (interpolated, held or reordered), not measured")
        elif outside_share > MAX_OUTSIDE_SHARE:
            b = self.envelope.bounds()
            status, reason = "inconclusive", (
                f"{100 * outside_share:.0f} % of the flight lay outside what the healthy training flight covered "
                f"(median motor voltage {b['throttle'][0]:.2f}-{b['throttle'][1]:.2f} V, commanded tilt up to "
                f"{b['tilt_deg']:.1f} deg): train on flights of this manoeuvre")
        elif first is not None:
            status = "fault"
        # the first episode explains the verdict; a loss of control after it adds its evidence, and names
        # the motor pinned at its maximum when the first episode named none
        exp = dict(first.explanation) if first is not None and first.explanation is not None else {}
        lost = next((e for e in self.episodes if e.rule == "loss of control"), None)
        if lost is not None and first is not lost:
            if not exp.get("components") and lost.explanation["components"]:
                exp.update({k: lost.explanation[k] for k in ("component_type", "components", "component_names")})
            exp["evidence"] = list(exp.get("evidence", [])) + lost.explanation["evidence"]
            exp.setdefault("channels", lost.explanation["channels"])
        minutes = c["scored"] * self.dt / 60.0
        return {"status": status, "reason": reason, "detected": first is not None,
                "first_alarm_s": None if first is None else first.start_s,
                "first_rule": None if first is None else first.rule,
                "episodes": [e.to_dict() for e in sorted(self.episodes, key=lambda e: (e.start_s, order[e.rule]))],
                "channels": exp.get("channels", []), "component_type": exp.get("component_type", "none"),
                "components": exp.get("components", []), "component_names": exp.get("component_names", []),
                "evidence": list(exp.get("evidence", [])), "loss_of_control": self.loss_of_control,
                "outside_share": outside_share, "repaired_share": repaired_share, "counts": dict(c),
                "alarms_per_minute": (len(self.episodes) / minutes) if minutes > 0 else 0.0,
                "scored_from_s": self.first_t, "scored_to_s": self.last_t}


def _is(values, flag: bool) -> np.ndarray:
    """Per sample: is the flag known and equal to `flag` (None and NaN are unknown)."""
    v = np.asarray(values)
    if v.dtype == bool:
        return v == flag
    out = np.zeros(v.shape, dtype=bool)
    for i, x in enumerate(v.ravel()):
        if x is not None and not (isinstance(x, float) and x != x):
            out[i] = bool(x) == flag
    return out


class _Done:
    """A result already computed, with the interface of a future."""

    def __init__(self, value):
        self.value = value

    def done(self) -> bool:
        return True

    def result(self):
        return self.value


def _threshold(name: str) -> float:
    from quadfdd.io.timeline import thresholds

    return getattr(thresholds, name)
