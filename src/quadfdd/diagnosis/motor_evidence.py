"""Which motor a flight's verdict may name: each motor's own evidence, one-sided, against its calibrated limit.

A motor is named only when its own evidence is beyond its calibrated limit, and the verdict names the
motor of the strongest such evidence over the whole flight, not the first alarm's:

- **Own evidence** of motor i: its loss, the mean of its variables in the motor stage (r_trim: the
  share of thrust the commands' pattern says it lost against the healthy pattern; r_eff: the
  effectiveness the recursive estimate says it lost), over the trailing window of the motor rule.
  One-sided by construction: a weak motor needs *more* command; a motor commanded less than its
  healthy share (the loop unloading it) has no loss. Every other motor is left out: one motor's
  evidence is its own, in the units of thrust.
- **Calibrated limit**, per motor, from the healthy training flights (`calibrate_motors`): the
  training mean of its loss plus z times the spread a new flight's window shows, √(σ_w² + τ²(1 + 1/N)):
  σ_w the spread of 5 s block means about their flight's mean, τ the spread of the N flights' means
  (the between-flight variation: a propeller remounted, the payload moved), never below its standard
  error, 0 with one flight (whose notes say so); z the normal quantile at the motor's equal part of
  the motor rule's share of the budget, per window. One motor's trim varying from flight to flight
  widens that motor's limit, not the others'.
- **Verdict** (`name_motors`): a loss of control names the motors pinned at their maximum; otherwise a
  calibrated alarm names the motor of the strongest own evidence over its limit. An alarm that no
  motor's own evidence explains (a heading offset, the trim of every motor changed together, a
  manoeuvre the model never saw) is not a motor fault: the verdict is ``inconclusive`` and says what
  departed. An uncalibrated model names motors only for a loss of control. Every episode keeps the
  motors its own explanation named; the verdict says when they disagree.
"""

from __future__ import annotations

import numpy as np

from quadfdd.diagnosis.rules import MeanRule
from quadfdd.diagnosis.variables import component_of

#: detection variables named in a departure's reason
DEPARTED_VARIABLES = 3


def motor_groups(names) -> dict[int, list[int]]:
    """Motor -> the indices of its variables among the motor stage's `names`."""
    out: dict[int, list[int]] = {}
    for j, v in enumerate(names):
        c = component_of(v)
        if c is not None:
            out.setdefault(c, []).append(j)
    return out


def own_stage(motor: int) -> str:
    """The calibration's name of a motor's own evidence ("motor 2")."""
    return f"motor {motor}"


def own_evidence(x: np.ndarray, groups: dict) -> dict:
    """Motor -> its own loss (n,) at each row of the motor stage's variables `x` (n, m): the mean of its
    variables (r_trim, r_eff: the share of thrust or effectiveness lost, never below 0)."""
    return {c: np.asarray(x, dtype=float)[:, cols].mean(axis=1) for c, cols in groups.items()}


def calibrate_motors(x: np.ndarray, names, blocks, flights, share: float, window_s: float) -> dict:
    """Each motor's own limit on the trailing `window_s` mean of its loss (module docstring), from the
    training rows' motor-stage variables `x` (n, m), their held-out block and flight ids.

    Returns motor -> ``limit``, ``mean``, ``within_sd`` (block means about their flight's mean),
    ``between_sd`` (flight means, at least their standard error; 0 with one flight), ``z``."""
    from scipy import stats

    groups = motor_groups(names)
    blocks, flights = np.asarray(blocks), np.asarray(flights)
    # each window of the rule is one draw a minute can alarm on: the motor's share per window
    per_window = max(share / max(len(groups), 1) * window_s / 60.0, 1e-12)
    z = float(stats.norm.isf(min(per_window, 0.5)))
    out = {}
    for c, loss in own_evidence(x, groups).items():
        means = {}
        for b in np.unique(blocks):
            rows = blocks == b
            means.setdefault(flights[rows][0], []).append(float(loss[rows].mean()))
        within = [v - np.mean(vs) for vs in means.values() for v in vs]
        within_sd = float(np.sqrt(np.sum(np.square(within)) / max(len(within) - len(means), 1)))
        flight_means = np.array([np.mean(vs) for vs in means.values()])
        se = within_sd / np.sqrt(np.mean([len(vs) for vs in means.values()]))
        n = len(flight_means)
        between_sd = max(float(np.std(flight_means, ddof=1)), se) if n >= 2 else 0.0
        mean = float(np.mean(loss))
        spread = float(np.sqrt(within_sd ** 2 + between_sd ** 2 * (1.0 + 1.0 / max(n, 1))))
        out[c] = {"limit": mean + z * spread, "mean": mean, "within_sd": within_sd, "between_sd": between_sd,
                  "z": z, "n_flights": n}
    return out


class MotorEvidence:
    """Each motor's own one-sided evidence over a flight (module docstring), fed the scored samples.

    Parameters
    ----------
    fdd : DoubleGranularityFDD
        A fitted flight pipeline with a motor stage and calibrated motors (``calibration_["motors"]``).
    dt : float
        The model's sample period (s).

    Attributes
    ----------
    peak : dict motor -> (float, float or None)
        The largest trailing mean over the limit (its ratio to the limit) and when.
    """

    def __init__(self, fdd, dt: float):
        cal = fdd.calibration_ or {}
        limits = {int(c): r["limit"] for c, r in (cal.get("motors") or {}).items()}
        window = cal.get("slow_s")
        self.groups = motor_groups(fdd.variables_.get("motor", []))
        self.active = window is not None and bool(self.groups) and all(c in limits for c in self.groups)
        self.rules = {c: MeanRule(float(window), max(float(limits[c]), 1e-9), dt) for c in self.groups} \
            if self.active else {}
        self.peak = {c: (0.0, None) for c in self.rules}

    def statistics(self, x: np.ndarray) -> dict:
        """Motor -> its own evidence (n,) at each row of the motor stage's variables `x` (n, m)."""
        if not self.active or not len(x):
            return {}
        return own_evidence(x, self.groups)

    def step(self, t: float, values: dict) -> list[int]:
        """One scored sample (each motor's own evidence, `statistics` at that row): the motors whose mean
        passed its limit at this sample (an episode of the motor rule starts), strongest first."""
        started = []
        for c, rule in self.rules.items():
            mean = rule.step(t, float(values[c]))
            if mean is None:
                continue
            ratio = mean / rule.limit
            if ratio > self.peak[c][0]:
                self.peak[c] = (ratio, t)
            if ratio > 1.0 and rule.open is None:
                rule.open = t
                started.append(c)
            elif ratio <= 1.0:
                rule.open = None
        return sorted(started, key=lambda c: -self.peak[c][0])

    def over(self) -> list[int]:
        """The motors whose own evidence passed its limit, strongest first."""
        return sorted((c for c, (p, _) in self.peak.items() if p > 1.0), key=lambda c: -self.peak[c][0])

    def lines(self) -> list[str]:
        """The evidence in sentences, strongest first."""
        if not self.active:
            return []
        ranked = sorted(self.peak, key=lambda c: -self.peak[c][0])
        parts = [f"motor {c} {self.peak[c][0]:.2f} (limit {100 * self.rules[c].limit:.1f} % of thrust"
                 + (f", at {self.peak[c][1]:.1f} s)" if self.peak[c][1] is not None else ")") for c in ranked]
        return [f"motors' own evidence (one-sided: only a motor needing more command counts; the peak of its "
                f"{self.rules[ranked[0]].window_s:g} s mean loss over its own calibrated limit): " + ", ".join(parts)] \
            if ranked else []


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
