"""Which motor a flight's verdict may name: each motor's own evidence, one-sided, against its calibrated limit.

A motor is named only when its own evidence is beyond its calibrated limit, and the verdict names the
motor of the strongest such evidence over the whole flight, not the first alarm's:

- **Own evidence** of motor i at a sample: the motor stage's statistic (max(T²/limit, SPE/limit)
  against the 99 % limits, as the motor rule computes it) of the vector in which only motor i's
  variables keep their value, every other variable at its healthy mean, and only a move in the
  loss direction counts: the motor stage monitors losses (r_trim, r_eff: a weak motor needs *more*
  command), so a value under the healthy mean is taken at the mean. A motor commanded *less* than
  its healthy share is a consequence (the loop unloading it), never the fault.
- **Calibrated limit**: its trailing mean over the motor rule's window against the motor rule's
  limit (the same window, the same calibrated scale, the same share of the budget: each motor's
  evidence is a projection of the motor statistic, never above it, so it alarms no more often).
- **Verdict** (`name_motors`): a loss of control names the motors pinned at their maximum; otherwise a
  calibrated alarm names the motor of the strongest own evidence over its limit. An alarm that no
  motor's own evidence explains (a heading offset, the trim of every motor changed together, a
  manoeuvre the model never saw) is not a motor fault: the verdict is ``inconclusive`` and says what
  departed. An uncalibrated model names motors only for a loss of control. Every episode keeps the
  motors its own explanation named; the verdict says when they disagree.
"""

from __future__ import annotations

import numpy as np

from quadfdd.diagnosis.isolation import limit_ratios
from quadfdd.diagnosis.rules import MeanRule
from quadfdd.diagnosis.variables import component_of

#: detection variables named in a departure's reason
DEPARTED_VARIABLES = 3


class MotorEvidence:
    """Each motor's own one-sided evidence over a flight (module docstring), fed the scored samples.

    Parameters
    ----------
    fdd : DoubleGranularityFDD
        A fitted flight pipeline with a motor stage and a calibrated motor rule.
    dt : float
        The model's sample period (s).

    Attributes
    ----------
    peak : dict motor -> (float, float or None)
        The largest trailing mean over the limit (its ratio to the limit) and when.
    """

    def __init__(self, fdd, dt: float):
        cal = fdd.calibration_ or {}
        self.monitor = fdd.monitors_.get("motor")
        self.limit, window = cal.get("motor_scale"), cal.get("slow_s")
        self.active = self.monitor is not None and self.limit is not None and window is not None
        names = fdd.variables_.get("motor", [])
        self.groups: dict[int, list[int]] = {}
        for j, v in enumerate(names):
            c = component_of(v)
            if c is not None:
                self.groups.setdefault(c, []).append(j)
        self.rules = {c: MeanRule(float(window), float(self.limit), dt) for c in self.groups} if self.active else {}
        self.peak = {c: (0.0, None) for c in self.rules}

    def statistics(self, x: np.ndarray) -> dict:
        """Motor -> its own evidence (n,) at each row of the motor stage's variables `x` (n, m)."""
        if not self.active or not len(x):
            return {}
        mean = np.asarray(self.monitor.mean_, dtype=float)
        out = {}
        for c, cols in self.groups.items():
            own = np.broadcast_to(mean, x.shape).copy()
            own[:, cols] = np.maximum(x[:, cols], mean[cols])
            out[c] = np.maximum(*limit_ratios(self.monitor, *self.monitor.statistics(own)))
        return out

    def step(self, t: float, values: dict) -> None:
        """One scored sample: each motor's own evidence (`statistics` at that row)."""
        for c, rule in self.rules.items():
            mean = rule.step(t, float(values[c]))
            if mean is not None and mean / rule.limit > self.peak[c][0]:
                self.peak[c] = (mean / rule.limit, t)

    def over(self) -> list[int]:
        """The motors whose own evidence passed its limit, strongest first."""
        return sorted((c for c, (p, _) in self.peak.items() if p > 1.0), key=lambda c: -self.peak[c][0])

    def lines(self) -> list[str]:
        """The evidence in sentences, strongest first."""
        if not self.active:
            return []
        ranked = sorted(self.peak, key=lambda c: -self.peak[c][0])
        parts = [f"motor {c} {self.peak[c][0]:.2f}" + (f" (at {self.peak[c][1]:.1f} s)" if self.peak[c][1] is not None
                                                       else "") for c in ranked]
        return [f"motors' own evidence (one-sided: only a motor needing more command counts; the peak of its "
                f"{self.rules[ranked[0]].window_s:g} s mean over its calibrated limit, {float(self.limit):.2f} x the "
                f"99 % limits): " + ", ".join(parts)] if ranked else []


def disagreement(episodes: list[dict]) -> str | None:
    """A sentence when the episodes' explanations name different motors, else None."""
    named = [(e["rule"], e["start_s"], tuple((e.get("explanation") or {}).get("components", []))) for e in episodes]
    sets = {m for _, _, m in named if m}
    if len(sets) < 2:
        return None
    return "the episodes name different motors: " + "; ".join(
        f"{rule} at {t:.1f} s: {','.join(map(str, m)) or '-'}" for rule, t, m in named)


def departed(explanation: dict) -> str:
    """What departed in an episode: its detection stage's largest contributions."""
    contrib = (explanation or {}).get("contributions", {}).get("detection", {})
    top = sorted(contrib, key=lambda v: -abs(contrib[v]))[:DEPARTED_VARIABLES]
    return ", ".join(top) if top else "the detection statistic"


def name_motors(verdict: dict, evidence: MotorEvidence | None, calibrated: bool, motor_names) -> dict:
    """`verdict` (the scorer's dict) with its motors named from the flight's strongest calibrated evidence
    (module docstring); the episodes are left as they are."""
    out = dict(verdict)
    lines = list(out.get("evidence", []))
    lost = out.get("loss_of_control")
    over = evidence.over() if evidence is not None and calibrated else []
    if evidence is not None and calibrated:
        lines += evidence.lines()
    motors = None
    if over:
        motors = over[:1]
        if len(over) > 1:
            lines.append("also over their own limits: " + ", ".join(f"motor {c}" for c in over[1:]))
    elif lost is not None:
        motors = list(lost.get("components", []))
    elif out["status"] == "fault":
        first = next((e for e in out["episodes"] if e["rule"] != "loss of control"), None)
        what = departed((first or {}).get("explanation"))
        largest = max(evidence.peak.items(), key=lambda kv: kv[1][0]) if evidence is not None and evidence.peak else None
        out["status"] = "inconclusive"
        out["reason"] = ("the flight departs from the healthy flights (" + (f"{first['rule']} rule at "
                         f"{first['start_s']:.1f} s, " if first else "") + f"most in {what}) but no motor's own "
                         "evidence passes its calibrated limit" + (f" (the largest, motor {largest[0]}, "
                         f"{largest[1][0]:.2f} x)" if largest else "") + ": a departure (a heading or trim "
                         "offset, every motor's trim changed together, a manoeuvre the model never saw), not a "
                         "motor fault")
        motors = []
    elif not calibrated:
        motors = []
    if motors is not None:
        out["components"] = motors
        out["component_type"] = "motor" if motors else "none"
        out["component_names"] = [f"{motor_names[c - 1]} motor ({c})" for c in motors]
    split = disagreement(out.get("episodes", []))
    if split:
        lines.append(split)
    out["evidence"] = lines
    return out
