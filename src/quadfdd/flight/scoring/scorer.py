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
   `LOSS_OF_CONTROL_DEG` on every sample for `LOSS_OF_CONTROL_HOLD_S` is a fault of its own kind, whatever the statistics say: the channel is the
   axis that left, the motors those pinned at their maximum in the second before; nothing after it is
   scored.
3. **Operating envelope** (`Envelope`). The flight condition (the motors' median command, the commanded
   tilt) must lie within what the healthy training flight covered. Rows outside it (a take-off climb, a
   landing descent, another manoeuvre) and rows the log reader repaired (column ``repaired``) are not
   scored; the verdict is ``inconclusive`` when most of the flight is outside (`MAX_OUTSIDE_SHARE`) or
   repaired (`MAX_REPAIRED_SHARE`).
4. **Rules**, each at its own calibrated share of the budget (`DoubleGranularityFDD.calibration_`):
   the fast rule (the detection stage over its calibrated limits for `persistence` scored samples), the
   slow rule (the mean over the last `slow_s` s of the detection ratio against its α-limits, each ratio
   at most at the fast limit, over its own limit), and the motor rule (the same mean of the motor stage's
   ratio, trim or effectiveness, over its own limit).
5. **Explanation.** When an alarm episode starts, the contributions explain the samples from its
   start to `explain_s` later (the slow rule: the `slow_s` s that raised the mean), through the
   pipeline's coarse and fine verdicts (`explain`); live, that runs off the sample path.

`close` ends the flight and gives its verdict (`FlightScorer.verdict`, a `Verdict`): `fault` (loss of
control, or any alarm episode; the first episode names channel and motors), `no fault`, or
`inconclusive` with the reason (budget not calibrated, flight outside the envelope, data mostly repaired).

The parts, one job each: `SampleGate` (step 1), `quadfdd.flight.scoring.judge` (the loss of control and the
verdict), `quadfdd.flight.scoring.episodes.FlightRules` (step 4, on the cores of `quadfdd.fdd.rules`,
at the pipeline's `rule_limits`), `quadfdd.flight.scoring.explain_queue` (step 5) and `ScoredSeries` (the
charts' statistics); `FlightScorer` feeds them in time order. The numbers of steps 1-4 come from the
compiled sample core (`quadfdd.flight.scoring.loops.sample_core`) or its numpy reference
(`quadfdd.flight.scoring.reference`), equal bit for bit; `update_row` scores one live sample by one compiled call
(`quadfdd.flight.scoring.row.row_path`), Python running only at the samples where something happens.
"""

from __future__ import annotations

import numpy as np

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.fdd.motor_evidence import motor_window, name_motors
from quadfdd.flight.columns import Rows
from quadfdd.flight.scoring import core_layout
from quadfdd.flight.scoring.core_layout import CoreLayout
from quadfdd.flight.scoring.episodes import STAGE_OF_RULE, FlightRules, RuleEvent
from quadfdd.flight.scoring.explain import SATURATION_WINDOW_S
from quadfdd.flight.scoring.explain_queue import RECENT_FORGET_ROWS, Explainer, RecentSamples
from quadfdd.flight.scoring.gate import SampleGate
from quadfdd.flight.scoring.judge import judge, loss_of_control
from quadfdd.flight.scoring.loops.sample_segment import C_BODY, C_T, F_ANG, N_FLAGS
from quadfdd.flight.scoring.plausibility import SignalCheck
from quadfdd.flight.scoring.reference import ReferencePath
from quadfdd.flight.scoring.row import sample_row
from quadfdd.flight.scoring.row.row_path import RowPath
from quadfdd.flight.scoring.scored import ScoredSeries, Slice
from quadfdd.flight.scoring.verdict import Counts, Episode, LossOfControl, ScorerEvent, Verdict

RULES = ("fast", "slow", "motor", "loss of control", "plausibility")


class FlightScorer:
    """The causal scorer of one flight with a fitted `FlightFDD` (module docstring).

    Parameters
    ----------
    model : FlightFDD
        Fitted (`FlightFDD.scorer` checks it).
    keep_series : bool
        Keep every scored sample's statistics (for the report's charts); a live stream keeps counts only.
    explain_now : callable, optional
        How an explanation is computed: ``explain_now(function, *args)`` returning a handle whose
        ``result()`` gives the explanation (default: at once). A live monitor passes a worker thread's
        ``submit``, so that no sample waits for one.
    source : str
        The flight's name, in messages.
    use_core : bool, optional
        Score with the compiled sample core (`quadfdd.flight.scoring.loops.sample_core`, numba; without numba the
        reference path); False: the numpy reference path; None (default): the core where loading it pays
        (`core_layout.core_pays`: once loaded, or once the process has scored enough samples). Both give the
        same numbers, bit for bit.

    Attributes
    ----------
    events : list of ScorerEvent
        Every event so far (`update` and `close` return the ones they caused).
    counts : Counts
        Samples seen, skipped (and why) and scored.
    limits : RuleLimits
        The limits the rules apply.
    series : dict
        `ScoredSeries` data (empty arrays without `keep_series`).
    verdict : Verdict or None
        The flight's verdict, set by `close`.
    """

    def __init__(self, model, keep_series: bool = True, explain_now=None, source: str = "the flight",
                 use_core: bool | None = None):
        self.source = source
        self.model, self.fdd = model, model.fdd_
        self.keep_series = keep_series
        fdd = self.fdd
        self.n_motors = model.airframe_.n_motors
        self.dt = 1.0 / model.rate_hz_
        cal = fdd.calibration_ or {}
        self.limits = fdd.rule_limits()
        self.slow_s = cal.get("slow_s")
        self.det = fdd.monitors_["detection"]
        self.stages = [s for s in ("detection", "coarse", "motor") if s in fdd.monitors_]
        self.envelope = model.envelope_
        segment = model.segment or {}
        self.min_throttle = segment.get("min_throttle", _threshold("MIN_THROTTLE"))
        # the take-off transient: the first seconds of every airborne segment are not scored
        self.settle_s = float(segment.get("skip_start", _threshold("SKIP_START")))
        self.used = model.angles_used_
        self._volts = schema.voltages(self.n_motors)
        sec = fdd.secondary_  # the rates its torques read, and the body rates of its effectiveness model
        rates = [*(sec.rates_ or []), *(schema.BODY_RATES if sec.effectiveness_ is not None else [])]
        need = [schema.TIME, *schema.ANGLES, *dict.fromkeys(rates), *self._volts]
        refs = [r for a, r in zip(schema.ANGLES, schema.REFS) if self.used[a] == "error"]
        self._counts = Counts()
        self.gate = SampleGate(need, refs, self.n_motors, self.min_throttle, self._counts)
        self.rules = FlightRules(self.limits, fdd.alarm.persistence, self.dt,
                                 None if self.slow_s is None else float(self.slow_s), "motor" in fdd.monitors_,
                                 model.airframe_.motor_names)
        keep_s = (self.slow_s or 0.0) + max(fdd.namer.explain_s or 0.0, self.dt) + SATURATION_WINDOW_S + 2 * self.dt
        self.recent = RecentSamples(keep_s, self.n_motors, self.dt)
        self.explainer = Explainer(fdd, self.stages, self.recent,
                                   {name: rule.limit for name, rule in self.rules.means.items()}, explain_now)
        self._series = ScoredSeries(self.stages)
        self.episodes: list[Episode] = []
        self.events: list[ScorerEvent] = []
        self.loss_of_control: LossOfControl | None = None
        self.plausibility = SignalCheck(self.n_motors, self.dt, model.airframe_.motor_names)
        self._reference = ReferencePath(model, self.stages, self.settle_s, self.rules, self.plausibility)
        # the compiled sample core, when numba is installed and the core computes every variable the stages read
        self.use_core = use_core
        self._kernels = self._core = self._row = self._row_kernel = None
        if use_core:
            self.attach_core(core_layout.compiled_core())
        self._first_t = self._last_t = None  # the first and last airborne sample's time read
        self.verdict: Verdict | None = None  # set by `close`

    def attach_core(self, kernels) -> None:
        """Score with the sample core's loops `kernels` (`sample_core_compiled`, or `sample_core` itself: the
        same loops uncompiled); None, or a model the core cannot score: the reference path. Before the
        first sample only."""
        self._kernels, self._core, self._row = kernels, None, None
        if kernels is not None:
            self._core = CoreLayout.build(self)
        if self._core is not None:
            self._core.bind_rules(self.rules, self.stages, self.fdd.variables_.get("motor", []))
            # the single-row path's call: `score_row` compiled with the core, else its plain loops (over the plain core)
            self._row_kernel = getattr(kernels, "score_row", sample_row.score_row)

    def _row_path(self) -> RowPath | None:
        """The single-row path, built at its first use (a log scored in chunks never builds it); None without
        a core."""
        if self._row is None and self._core is not None:
            self._row = RowPath(self._core, self.rules, self.recent, self.gate.need, float(self.min_throttle),
                                self.dt, self.keep_series, self._row_kernel)
            self._row.refresh(self.explainer, self.loss_of_control is not None)
        return self._row

    @property
    def series(self) -> dict:
        """The scored samples' statistics (`ScoredSeries.data`: arrays; empty without `keep_series`)."""
        return self._series.data

    @property
    def counts(self) -> Counts:
        """Samples seen, skipped (and why) and scored so far."""
        self._flush()
        return self._counts

    @property
    def first_t(self) -> float | None:
        """The first airborne sample's time (None before one)."""
        self._flush()
        return self._first_t

    @property
    def last_t(self) -> float | None:
        """The last airborne sample's time read (None before one)."""
        self._flush()
        return self._last_t

    def _flush(self) -> None:
        """What the single-row path kept in its buffers since: counts, times, the open episodes' peaks."""
        times = self._row.flush(self._counts) if self._row is not None else None
        if times is not None:
            if self._first_t is None:
                self._first_t = times[0]
            self._last_t = times[1]

    # ------------------------------------------------------------------------------- feeding
    def update(self, cols) -> list[ScorerEvent]:
        """Score the next samples (a mapping of column -> 1-D array, in time order; or -> one value each: one
        sample); returns the events."""
        row = self._row
        if row is None:
            return self._update(cols)
        self._flush()
        try:
            return self._update(cols)
        finally:  # the mapping set which inputs the core reads; the rings and the recent samples may have grown
            row.forget()
            row.refresh(self.explainer, self.loss_of_control is not None)

    def update_row(self, sample) -> list[ScorerEvent]:
        """Score one sample (a mapping of column -> one value: a number, a flag, or None: unknown, NaN); returns
        the events. `update` of one sample, by the single-row path of the compiled core where there is one
        (`quadfdd.flight.scoring.row.row_path`): one compiled call, and Python only where something happens."""
        row = self._row if self._row is not None else self._row_path()
        if row is None or self.verdict is not None or not row.pack(sample):
            return self.update({k: np.nan if v is None else v for k, v in sample.items()})
        status = row.kernel(*row.args)
        if status == sample_row.ROW_QUIET:
            return []
        if status == sample_row.ROW_RESERVE:  # the mean rules' rings are full: grown, and the row scored again
            self.rules.windows.reserve(1)
            row.refresh()
            status = row.kernel(*row.args)
            if status == sample_row.ROW_QUIET:
                return []
        before = len(self.events)
        row.finished += 1
        if status == sample_row.ROW_DUE:  # a quiet row (in the recent samples already) where the explainer acts
            self.events += self.explainer.due(row.time())
            row.refresh(self.explainer, self.loss_of_control is not None)
            return self.events[before:]
        self._flush()  # an airborne row where something happens: finished as a chunk of one
        flags = row.flags
        r = self._core_slice(row.x, row.feats, row.out, row.scored, int(flags[sample_row.FL_STOP]),
                             row.idx[:int(flags[sample_row.FL_NS])], row.ruled())
        self._commit(r)
        row.refresh(self.explainer, self.loss_of_control is not None)
        return self.events[before:]

    def prepare_rows(self) -> None:
        """Load the single-row path's compiled code now (a live monitor's start), so that the first sample
        `update_row` scores does not wait for it; nothing without a compiled core."""
        row = self._row_path()
        if row is not None:
            row.load()

    def _update(self, cols) -> list[ScorerEvent]:
        if self.verdict is not None:
            raise QuadfddError(f"the scorer of {self.source} is closed: score another flight with a new scorer")
        t = np.atleast_1d(np.asarray(cols[schema.TIME], dtype=float))
        n = len(t)
        if n == 0:
            return []
        if self.use_core is None:  # chosen at the first samples: the compiled core where its start pays
            self.use_core = core_layout.core_pays(n)
            if self.use_core:
                self.attach_core(core_layout.compiled_core())
        core = self._core
        if core is None:
            cols = Rows(cols)  # (each column as an array at its first read: the columns the model reads)
        self.gate.check(cols)
        self._counts.seen += n
        before = len(self.events)
        x = None
        if core is not None:
            x, present = core.pack(cols, n)
            missing = [c for c in core.required if not present[core.index[c]]]
            if missing:
                raise QuadfddError(f"the samples lack the column(s) {', '.join(missing)} the model's stages read")
            kind, throttle, tilt = np.empty(n, dtype=np.int64), np.empty(n), np.empty(n)
            c = core.counts
            self._kernels.gate_rows(x, core.columns, core.need, float(self.min_throttle), present, kind, throttle,
                                    tilt, c)
            if c.any():
                self._counts.unusable += int(c[0])
                self._counts.no_setpoint += int(c[1])
                self._counts.grounded += int(c[2])
                c[:] = 0
        else:
            kind, throttle, tilt = self.gate.kinds(cols, n)
        repaired = (np.atleast_1d(np.asarray(cols["repaired"])).astype(bool) if "repaired" in cols
                    else np.zeros(n, dtype=bool))
        # maximal slices of rows of one kind: the airborne ones are scored in one vectorised pass
        if n == 1:
            slices = ((0, 1),)
        else:
            edges = np.flatnonzero(np.diff(kind)) + 1
            slices = zip(np.concatenate([[0], edges]), np.concatenate([edges, [n]]))
        for a, b in slices:
            if kind[a] == 1:
                self._airborne(cols, x, slice(a, b), throttle[a:b], tilt[a:b], repaired[a:b])
            elif kind[a] == 0:
                self._reference.close_segment()  # on the ground: the next airborne sample starts afresh
                if core is not None:
                    core.close_segment()
        return self.events[before:]

    def skip_unreadable(self) -> None:
        """Count a sample that could not be read at all (no usable time stamp): unusable, not seen."""
        self.gate.unusable()

    def _airborne(self, cols, x, rows: slice, throttle, tilt, repaired):
        if self.loss_of_control is not None:
            return  # nothing after a loss of control is scored
        if self._core is not None:
            r = self._scored_core(x[rows], throttle, tilt, repaired)
        else:
            r, found = self._reference.scored(cols, rows, throttle, tilt, repaired)
            self._told(found)
        self._commit(r)

    def _commit(self, r: Slice) -> None:
        """What the scorer does with a scored slice: the recent samples, the counts, the rules' events and the
        explanations in time order, a loss of control, the series."""
        t, stop = r.t, r.stop
        n = len(t)
        m = min(stop + 1, n)  # the samples this chunk reads (the one that lost control included)
        at = {}  # chunk row -> the rules' events there
        for e in r.events:
            at.setdefault(int(r.idx[e.index]), []).append(e)
        m_ratio = r.motor_ratio if r.motor_ratio is not None else np.full(n, np.nan)
        self._last_t = float(t[m - 1])
        ex = self.explainer  # (a long chunk: only the samples a reader may still see; the rest would be forgotten)
        since = (ex.first_read(float(t[0]), self._last_t, float(t[min(at)]) if at else None)
                 if m > RECENT_FORGET_ROWS else None)
        self.recent.add(t[:m], r.scored, r.vectors, r.ratio[:m], m_ratio[:m], r.vector_columns, since)
        if self._first_t is None:
            self._first_t = float(t[0])
        c = self._counts
        c.airborne += m
        c.settling, c.repaired, c.outside, c.scored = (c.settling + r.tally[0], c.repaired + r.tally[1],
                                                       c.outside + r.tally[2], c.scored + r.tally[3])
        if at or ex.waiting or ex.next_due() is not None:
            self._walk(t, stop, at)
        if since is not None:  # a long chunk: its recent samples held only as long as a reader may see them
            self.recent.forget(self._last_t)
        if stop < n:
            self._lose_control(float(t[stop]), r.angles(stop))
        if self.keep_series:
            stats, motor_x = r.statistics()
            self._series.add(r.idx, t, r.ratio, r.slow, r.motor_ratio, stats, motor_x)

    def _walk(self, t, stop: int, at: dict) -> None:
        """Samples 0..stop-1 of a chunk in time order where something happens, as if each were read in
        turn: an explanation falls due (`Explainer.due`: at every sample while one is being computed, else
        at the first sample at or past the earliest pending window's end), then the rules' events there
        (`at`: row -> events)."""
        rows = sorted(at)
        i, k = 0, 0
        while i < stop:
            if self.explainer.waiting:
                j = i
            else:
                j = rows[k] if k < len(rows) else stop
                b = self.explainer.next_due()
                if b is not None:
                    past = t[i:j] >= b
                    if past.any():
                        j = i + int(np.argmax(past))
                if j >= stop:
                    return
            self.events += self.explainer.due(float(t[j]))
            if k < len(rows) and rows[k] == j:
                for e in at[j]:
                    self._rule_event(e)
                k += 1
            i = j + 1

    def _scored_core(self, x, throttle, tilt, repaired):
        """`_scored` by the compiled sample core (`quadfdd.flight.scoring.loops.sample_core.slice_rows`)."""
        core = self._core
        ci = core.columns
        has_rates = bool(core.present[ci[C_BODY]] and core.present[ci[C_BODY + 1]] and core.present[ci[C_BODY + 2]])
        feats, out, scored, stop, idx, ruled = core.slice(self._kernels, x, repaired, throttle, tilt, self.dt, has_rates)
        return self._core_slice(x, feats, out, scored, stop, idx, ruled)

    def _core_slice(self, x, feats, out, scored, stop: int, idx, ruled) -> Slice:
        """The `Slice` of the core's outputs over an airborne slice `x` (a chunk's, or the single row's)."""
        core, idx = self._core, idx.copy()  # (`idx`: the core's scratch, which the next chunk writes over)
        ci = core.columns
        tally = core.tally
        if tally[4]:
            for s in self.stages:  # raises the monitor's error naming the columns
                self.fdd.monitors_[s].statistics(feats[:, core.stage_idx[s]])
        t = x[:, ci[C_T]]
        m = min(stop + 1, len(t))
        if tally[5]:
            found = np.flatnonzero(core.found_row >= 0)
            order = sorted(found, key=lambda key: (core.found_row[key], key))
            self._told(self.plausibility.found([(int(key), float(core.found_start[key]),
                                                 float(t[core.found_row[key]])) for key in order]))
        fast_value, code, start, peak, mean, mcode, mpeak = ruled
        slow, rule_events = self.rules.collect(t[idx], fast_value, code, start, peak, mean, mcode, mpeak)
        j_motor = self.stages.index("motor") if "motor" in self.stages else None

        def statistics():
            return ({s: (out[:, N_FLAGS + 3 * j], out[:, N_FLAGS + 3 * j + 1]) for j, s in enumerate(self.stages)},
                    feats[np.ix_(idx, core.stage_idx["motor"])] if j_motor is not None else None)

        return Slice(t, stop, scored[:m].copy(), idx, slow, rule_events, tuple(int(v) for v in tally[:4]),
                     feats, out[:, N_FLAGS + 2], None if j_motor is None else out[:, N_FLAGS + 3 * j_motor + 2],
                     lambda i: feats[i, ci[F_ANG]:ci[F_ANG] + 3], statistics, core.vector_idx)

    def _told(self, findings) -> None:
        """Plausibility findings as episodes and events."""
        for ep in findings:
            self.episodes.append(ep)
            self.events.append(ScorerEvent("alarm", ep.confirmed_s, "plausibility", ep.explanation["evidence"][0],
                                           {"rule": "plausibility", "start_s": ep.start_s}))
            self.events.append(ScorerEvent("explanation", ep.confirmed_s, "plausibility", ep.explanation["verdict"],
                                           {"rule": "plausibility", "start_s": ep.start_s,
                                            **{k: ep.explanation[k] for k in
                                               ("channels", "component_type", "components", "component_names")}}))

    def _rule_event(self, e: RuleEvent) -> None:
        ep, name = e.episode, e.episode.rule
        stage = STAGE_OF_RULE[name]
        if name == "motor" and self.rules.motors:  # a motor's own loss: its episode names it already
            motor = ep.explanation["components"][0]
            if e.kind == "alarm":
                self.episodes.append(ep)
                self.events.append(ScorerEvent("alarm", ep.confirmed_s, stage, ep.explanation["evidence"][0],
                                               {"rule": name, "start_s": ep.start_s, "components": [motor]}))
                self.events.append(ScorerEvent("explanation", ep.confirmed_s, "fine", ep.explanation["verdict"],
                                               {"rule": name, "start_s": ep.start_s,
                                                **{k: ep.explanation[k] for k in
                                                   ("channels", "component_type", "components", "component_names")}}))
            else:
                self.events.append(ScorerEvent("clear", ep.stop_s, stage, f"motor {motor}'s loss is back under its "
                                               "limit", {"rule": name, "components": [motor]}))
        elif name in self.rules.means and e.kind == "alarm":
            rule = self.rules.means[name]
            self._start(ep, f"the {rule.window_s:g} s mean of the {stage} statistic is {e.value:.2f} x its 99 % "
                            f"limits (its own limit {rule.limit:.2f})", ep.start_s - rule.window_s, ep.start_s)
        elif name in self.rules.means:
            self.events.append(ScorerEvent("clear", ep.stop_s, stage, f"the {stage} mean is back under its limit",
                                           {"rule": name}))
        elif e.kind == "alarm":
            k = self.rules.fast.k
            end = ep.start_s + (max(1, round((self.fdd.namer.explain_s or self.dt) / self.dt)) - 0.5) * self.dt
            self._start(ep, f"{stage} over its calibrated limit for {k} samples ({e.value:.1f} x limit)",
                        ep.start_s, end)
        else:
            self.events.append(ScorerEvent("clear", ep.stop_s, stage,
                                           f"{stage} back inside its limits for {self.rules.fast.k} samples",
                                           {"rule": name}))

    def _start(self, ep: Episode, message: str, window_start: float, window_end: float):
        self.episodes.append(ep)
        self.events.append(ScorerEvent("alarm", ep.confirmed_s, STAGE_OF_RULE[ep.rule], message,
                                       {"rule": ep.rule, "start_s": ep.start_s}))
        explained = sum(1 for e in self.episodes if e.explanation is not None)
        if self.explainer.add(ep, window_start, window_end, explained):
            self.events += self.explainer.due(ep.confirmed_s)

    def _lose_control(self, t: float, angles):
        lost, ep = loss_of_control(t, angles, self.recent.pinned(t), self.model.airframe_.motor_names)
        self.loss_of_control = lost
        for open_ep in self.rules.open_episodes():
            open_ep.stop_s = t
        self.episodes.append(ep)
        self.events.append(ScorerEvent("loss of control", t, "detection", ep.explanation["verdict"],
                                       {"rule": "loss of control", "channels": [lost.channel],
                                        "components": lost.components}))

    # -------------------------------------------------------------------------------- verdict
    def close(self) -> list[ScorerEvent]:
        """End the flight: explain what is still pending, set `verdict` and leave the core's scratch to the model's
        next flight; returns the events this caused (none when already closed)."""
        if self.verdict is not None:
            return []
        self._flush()
        before = len(self.events)
        self.events += self.explainer.due(self.last_t if self.last_t is not None else 0.0, final=True)
        self.events += self.explainer.collect(wait=True)
        verdict = judge(self.episodes, self._counts, self.loss_of_control, self.fdd.calibration_,
                        self.limits.calibrated, self.envelope, self.dt, (self.first_t, self.last_t))
        self.verdict = name_motors(verdict, self.rules.motor_peaks, dict(self.limits.motors), motor_window(self.slow_s),
                                   self.limits.calibrated, self.model.airframe_.motor_names,
                                   motors=(self.fdd.calibration_ or {}).get("motors"), levels=self.rules.motor_levels,
                                   span=(self.first_t, self.last_t), flight_levels=self.rules.motor_flight_levels)
        if self._core is not None:
            self._core.release()
        return self.events[before:]


def _threshold(name: str) -> float:
    from quadfdd.logs.timeline import thresholds

    return getattr(thresholds, name)
