"""Online scoring of a live sample stream with a fitted `FlightFDD` (`quadfdd live`).

Each sample (a dict with the columns of a flight-log frame, as `quadfdd.io.mavlink_stream` yields
them) is scored as it arrives:

1. samples while disarmed, landed or below the model's ``min_throttle`` are skipped (not airborne);
2. the angles are transformed as in training (angle − setpoint, or the heading high-passed by the
   same `HeadingHighPass` recursion);
3. the secondary variables of that one sample (aerodynamic and body gyroscopic torques; drive
   residuals when ``Vc*`` are sent) are computed, and each stage's T² and SPE come from
   `PCAMonitor.score_one`: O(m·A) per sample and stage. The rotor stage, whose variables need the
   rotor-speed history (derivatives, the motor model), is not scored live;
4. the persistence rule of the offline pipeline: a stage alarms when `persistence` consecutive
   samples are over a limit, and clears after as many inside;
5. `verdict_samples` samples after a detection alarm, the offline procedure diagnoses the buffered
   recent samples (up to `buffer_seconds`) and the verdict (channels, component type, motors) is
   reported once per alarm episode.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from quadfdd import schema
from quadfdd.diagnosis.flight import HeadingHighPass, _monitor_frame
from quadfdd.errors import QuadfddError
from quadfdd.io import segment_thresholds as seg_defaults

LIVE_STAGES = ("detection", "coarse", "motor")


@dataclass
class LiveEvent:
    """Something the live monitor reports: ``alarm``, ``clear`` or ``verdict``.

    Attributes
    ----------
    kind : str
    t : float
        Sample time (s, the stream's clock).
    stage : str
    message : str
    data : dict
    """

    kind: str
    t: float
    stage: str
    message: str
    data: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "t": self.t, "stage": self.stage, "message": self.message, **self.data}


class LiveMonitor:
    """Scores samples one by one with a fitted `FlightFDD`.

    Parameters
    ----------
    model : FlightFDD
        Fitted.
    verdict_samples : int
        Samples after a detection alarm before the verdict is computed.
    buffer_seconds : float
        Recent history kept for the verdict.

    Attributes
    ----------
    n_seen, n_scored : int
        Samples received, and scored (airborne).
    n_skipped : int
        Samples skipped because a value they need is missing or not finite (NaN, inf).
    events : list of LiveEvent
    """

    def __init__(self, model, verdict_samples: int = 10, buffer_seconds: float = 30.0):
        model._check_fitted()
        if int(verdict_samples) != verdict_samples or verdict_samples < 1:
            raise QuadfddError(f"verdict_samples must be a whole number >= 1, got {verdict_samples}")
        self.model = model
        self.fdd = model.fdd_
        self.verdict_samples = int(verdict_samples)
        self.buffer_seconds = float(buffer_seconds)
        self.stages = [s for s in LIVE_STAGES if s in self.fdd.monitors_]
        self.min_throttle = (model.segment or {}).get("min_throttle", seg_defaults.MIN_THROTTLE)
        self.n_motors = model.airframe_.n_motors
        self._heading = HeadingHighPass(model.heading_tau)
        self._over = dict.fromkeys(self.stages, 0)
        self._inside = dict.fromkeys(self.stages, 0)
        self._alarmed = dict.fromkeys(self.stages, False)
        self._since_alarm = None
        self._buffer: deque = deque()
        self.n_seen = self.n_scored = self.n_skipped = 0
        self.events: list[LiveEvent] = []

    @property
    def notes(self) -> list[str]:
        out = []
        if "rotor" in self.fdd.monitors_:
            out.append("the rotor stage is not scored live (its variables need the rotor-speed history)")
        return out

    def _airborne(self, s: dict) -> bool:
        if s.get(schema.ARMED) is False or s.get(schema.LANDED) is True:
            return False
        volts = [s[f"V{i}"] for i in range(1, self.n_motors + 1)]
        return s[schema.BATTERY_V] > 0 and np.mean(volts) / s[schema.BATTERY_V] >= self.min_throttle

    def _row(self, s: dict) -> dict:
        row = {k: float(s[k]) for k in [schema.TIME, *schema.ANGLES, *schema.RATES, *schema.voltages(self.n_motors)]}
        row.update({k: float(s[k]) for k in schema.commanded(self.n_motors) if k in s})
        for angle, ref in zip(schema.ANGLES, schema.REFS):
            how = self.model.angles_used_[angle]
            if how == "error":
                if s.get(ref) is None:
                    raise QuadfddError(f"the model uses the angle error {angle} − {ref}, but the stream sends no "
                                       "attitude setpoint (ATTITUDE_TARGET); fit a model with --angles raw")
                row[angle] = float(s[angle]) - float(s[ref])
            elif how == "highpass":
                row[angle] = self._heading.step(row[schema.TIME], float(s[angle]))
        return row

    def _usable(self, s: dict) -> bool:
        """Every value the scoring reads is a finite number (a NaN would stick in the heading filter)."""
        keys = [schema.TIME, *schema.ANGLES, *schema.RATES, *schema.voltages(self.n_motors), schema.BATTERY_V]
        keys += [k for k in (*schema.commanded(self.n_motors), *schema.REFS) if s.get(k) is not None]
        try:
            return all(np.isfinite(float(s[k])) for k in keys)
        except (KeyError, TypeError, ValueError):
            return False

    def update(self, sample: dict) -> list[LiveEvent]:
        """Score one sample; returns the events it caused (often none). Unusable samples are counted
        in `n_skipped` and otherwise ignored."""
        self.n_seen += 1
        if not self._usable(sample):
            self.n_skipped += 1
            return []
        if not self._airborne(sample):
            return []
        row = self._row(sample)
        self.n_scored += 1
        frame = pd.DataFrame([row])
        feats = pd.concat([frame, self.fdd.secondary_.transform(frame)], axis=1).iloc[0]
        t = row[schema.TIME]
        self._buffer.append(row)
        while self._buffer and t - self._buffer[0][schema.TIME] > self.buffer_seconds:
            self._buffer.popleft()
        events = []
        for stage in self.stages:
            mon = self.fdd.monitors_[stage]
            t2, spe = mon.score_one(feats[self.fdd.variables_[stage]].to_numpy(dtype=float))
            ratio = max(t2 / mon.t2_limit_, spe / mon.spe_limit_ if mon.spe_limit_ > 0 else 0.0)
            events += self._persistence(stage, t, ratio, t2, spe)
        if self._since_alarm is not None:
            self._since_alarm += 1
            if self._since_alarm == self.verdict_samples:
                events.append(self._verdict(t))
        self.events += events
        return events

    def _persistence(self, stage, t, ratio, t2, spe) -> list[LiveEvent]:
        k = self.fdd.persistence
        if ratio > 1.0:
            self._over[stage] += 1
            self._inside[stage] = 0
        else:
            self._inside[stage] += 1
            self._over[stage] = 0
        data = {"t2": t2, "spe": spe, "ratio": ratio}
        if not self._alarmed[stage] and self._over[stage] >= k:
            self._alarmed[stage] = True
            if stage == "detection":
                self._since_alarm = 0
            return [LiveEvent("alarm", t, stage, f"{stage} over its limit for {k} samples ({ratio:.1f} x limit)", data)]
        if self._alarmed[stage] and self._inside[stage] >= k:
            self._alarmed[stage] = False
            if stage == "detection":
                self._since_alarm = None
            return [LiveEvent("clear", t, stage, f"{stage} back inside its limits for {k} samples", data)]
        return []

    def _verdict(self, t) -> LiveEvent:
        frame = _monitor_frame(pd.DataFrame(list(self._buffer)).assign(steady=True), 0)
        try:
            diag = self.fdd.diagnose(frame)[0]
        except QuadfddError as exc:
            return LiveEvent("verdict", t, "fine", f"no verdict: {exc}")
        return LiveEvent("verdict", t, "fine", diag.verdict(),
                         {"channels": diag.channels, "component_type": diag.component_type,
                          "components": diag.components, "component_names": diag.component_names})
