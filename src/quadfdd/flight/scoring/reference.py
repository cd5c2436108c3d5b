"""The numpy reference path of the flight scorer's airborne slices (`ReferencePath`): the monitored angles and
the secondary variables (`SegmentStream`), the settling rule, the envelope, every stage's T² and SPE, the
rules (`FlightRules.run`) and the plausibility check, each by its own object. The compiled sample core
(`quadfdd.flight.scoring.loops.sample_core`) is held equal to it bit for bit: where numpy would sum in an order of
its own (BLAS, pairwise sums) these sum in the core's (`quadfdd.core.ordered`, `PCAMonitor.ordered_statistics`),
so that the default may take either path (`core_layout.core_pays`) with the same result."""

from __future__ import annotations

import numpy as np

from quadfdd.core import schema
from quadfdd.fdd.motor_evidence import motor_groups, own_evidence
from quadfdd.fdd.rules import monitor_ratio
from quadfdd.flight.columns import Rows
from quadfdd.flight.scoring.envelope import Settling
from quadfdd.flight.scoring.judge import LostControl
from quadfdd.flight.scoring.scored import Slice


class ReferencePath:
    """Scores the airborne slices of one flight in numpy, with the filters of the current airborne segment
    (`close_segment` when the vehicle is on the ground: the next airborne sample starts them afresh).

    `model` is the fitted `FlightFDD`, `stages` the scored stages, `settle_s` the take-off transient (s),
    `rules` the flight's `FlightRules`, `plausibility` its `SignalCheck`."""

    def __init__(self, model, stages, settle_s: float, rules, plausibility):
        self.model, self.fdd, self.envelope = model, model.fdd_, model.envelope_
        self.stages, self.settle_s, self.rules, self.plausibility = list(stages), settle_s, rules, plausibility
        self.volts = schema.voltages(model.airframe_.n_motors)
        self.motor_groups = motor_groups(self.fdd.variables_.get("motor", []))
        self.segment = self.settle = self.lost = None

    def close_segment(self) -> None:
        self.segment = None

    def scored(self, cols, rows: slice, throttle, tilt, repaired) -> tuple[Slice, list]:
        """The airborne rows `rows` of a chunk `cols`: (their `Slice`, the plausibility check's findings)."""
        t, angles, raw, rates, xs, stats, command, inside, lost, settle = self._numbers(cols, rows, throttle, tilt)
        n = len(t)
        ratio, motor_ratio = stats["detection"][2], stats["motor"][2] if "motor" in stats else None
        # the samples up to a loss of control (which ends the flight's scoring) and which of them are scored
        stop = int(np.argmax(lost)) if lost.any() else n
        m = min(stop + 1, n)
        settling = settle(m)
        scored = inside[:m] & ~repaired[:m] & ~settling
        idx = np.flatnonzero(scored[:stop])
        own = own_evidence(xs["motor"][idx], self.motor_groups) if self.rules.motors else None
        slow, rule_events = self.rules.run(t[idx], ratio[idx], None if motor_ratio is None else motor_ratio[idx], own)
        found = self.plausibility.update(t[:m], raw[:m], None if rates is None else rates[:m], command[:m], ~repaired[:m])
        read = slice(0, stop)  # the samples counted by why they are (not) scored: not the one that lost control
        sett, rep, ins = settling[read], repaired[read], inside[read]
        tally = (int(np.sum(sett)), int(np.sum(rep & ~sett)), int(np.sum(~ins & ~rep & ~sett)), int(np.sum(scored[read])))
        vectors = np.column_stack([angles[:m], command[:m]] + [xs[s][:m] for s in self.stages])
        return Slice(t, stop, scored, idx, slow, rule_events, tally, vectors, ratio, motor_ratio,
                     lambda i: angles[i], lambda: (stats, xs["motor"][idx] if "motor" in xs else None)), found

    def _numbers(self, cols, rows: slice, throttle, tilt):
        """The reference path (numpy) of an airborne chunk: (t, monitored angles, raw angles, body rates or
        None, each stage's variables, each stage's (T², SPE, ratio to the α-limits), commands, inside, lost control, settling(m))."""
        chunk = Rows(cols, rows)
        t = chunk[schema.TIME].astype(float)
        if self.segment is None:
            self.segment = self.model.segment_stream()
            self.settle = Settling(self.settle_s)
            self.lost = LostControl()
            self.plausibility.reset()
        n = len(t)
        reached = self.envelope.reached(throttle) if self.envelope is not None else np.ones(n, dtype=bool)
        angles, x = self.segment.update(chunk)
        inside = self.envelope.inside(throttle, tilt) if self.envelope is not None else np.ones(n, dtype=bool)
        stats = {}
        for s in self.stages:
            t2, spe = self.fdd.monitors_[s].ordered_statistics(x[s])  # the core's arithmetic
            stats[s] = t2, spe, monitor_ratio(self.fdd.monitors_[s], t2, spe)
        bat = chunk.get(schema.BATTERY_V)
        v = np.column_stack([chunk[c] for c in self.volts]).astype(float)
        command = v / np.maximum(bat[:, None], 1e-9) if bat is not None else np.full_like(v, np.nan)
        raw = np.column_stack([np.asarray(chunk[c], dtype=float) for c in schema.ANGLES])
        rates = (np.column_stack([np.asarray(chunk[c], dtype=float) for c in schema.BODY_RATES])
                 if all(c in chunk for c in schema.BODY_RATES) else None)

        def settle(m):
            return self.settle.steps(t[:m], reached[:m])

        return t, angles, raw, rates, x, stats, command, inside, self.lost.update(t, angles), settle
