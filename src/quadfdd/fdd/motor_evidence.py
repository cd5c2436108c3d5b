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
  σ_w the spread of the means of blocks as long as the window about their flight's mean, τ the spread of the N flights' means
  (the between-flight variation: a propeller remounted, the payload moved), never below its standard
  error nor below σ_w: two flights differ at least as much as two stretches of one flight, and one
  flight shows no more than that (the physical floor); z the normal quantile at the motor's equal part of
  the motor rule's share of the budget, per window. One motor's trim varying from flight to flight
  widens that motor's limit, not the others'.
- **The motor rule** (`quadfdd.flight.scoring.episodes.FlightRules`): an episode while a motor's own mean is
  over its own limit; it names that motor. It replaces the motor stage's T²/SPE mean, whose one limit
  every motor's flight-to-flight variation widened.
- **Verdict** (`name_motors`): the motor of the strongest own evidence over its limit; else a loss of
  control names the motors pinned at their maximum, or, when none was pinned and the model is
  calibrated, the motors of the strongest calibrated episode (its peak over its limit) that named any. An alarm that no
  motor's own evidence explains (a heading offset, the trim of every motor changed together, a
  manoeuvre the model never saw) is not a motor fault: the verdict is ``inconclusive`` and says what
  departed. An uncalibrated model names motors only for a loss of control. A verdict that implausible
  signals lead (`quadfdd.flight.scoring.judge`) keeps the sensor or pinned motor they name. Every episode keeps the
  motors its own explanation named; the verdict says when they disagree.
"""

from __future__ import annotations

import numpy as np

from quadfdd.fdd.variables import component_of
from quadfdd.monitoring.limits import chi2_quantile, normal_quantile, normal_tail

#: detection variables named in a departure's reason
DEPARTED_VARIABLES = 3


#: the between-flight spread used is the upper confidence bound of the flights' spread at this level (one-sided
#: chi-square; None: the point estimate)
SPREAD_BOUND = None


#: window (s) of each motor's trailing mean loss; None: the slow rule's window (`benchmarks/flight_subsets.py
#: --sensitivity` prints the verdicts of every training subset against it)
MOTOR_WINDOW_S = None


def motor_window(slow_s):
    """The window (s) of the motor rule: `MOTOR_WINDOW_S`, or the slow rule's `slow_s`."""
    return slow_s if MOTOR_WINDOW_S is None or slow_s is None else float(MOTOR_WINDOW_S)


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
    training rows' motor-stage variables `x` (n, m), their block (`window_s` long) and flight ids.

    Returns motor -> ``limit``, ``mean``, ``within_sd`` (block means about their flight's mean),
    ``between_sd`` (flight means, at least their standard error and `within_sd`), ``z``."""

    groups = motor_groups(names)
    blocks, flights = np.asarray(blocks), np.asarray(flights)
    # each window of the rule is one draw a minute can alarm on: the motor's share per window
    per_window = max(share / max(len(groups), 1) * window_s / 60.0, 1e-12)
    z = -float(normal_quantile(min(per_window, 0.5)))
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
        # two flights differ at least as much as two stretches of one flight: the floor of the spread; the
        # spread of n flights is known to its sampling uncertainty: its upper bound at `SPREAD_BOUND`
        tau = float(np.std(flight_means, ddof=1)) if n >= 2 else 0.0
        if n >= 2 and SPREAD_BOUND is not None:
            tau *= float(np.sqrt((n - 1) / chi2_quantile(SPREAD_BOUND, n - 1)))
        between_sd = max(tau, se, within_sd)
        mean = float(np.mean(loss))
        spread = float(np.sqrt(within_sd ** 2 + between_sd ** 2 * (1.0 + 1.0 / max(n, 1))))
        out[c] = {"limit": mean + z * spread, "mean": mean, "within_sd": within_sd, "between_sd": between_sd,
                  "z": z, "n_flights": n, "window_s": float(window_s)}
    return out


def own_explanation(motor: int, mean: float, limit: float, window_s: float, motor_names) -> dict:
    """The explanation of a motor rule's episode: the motor whose own loss passed its limit."""
    name = f"{motor_names[motor - 1]} motor ({motor})"
    return {"verdict": f"motor fault: {name}", "channels": [], "component_type": "motor", "components": [motor],
            "component_names": [name], "evidence": [
                f"motor {motor}: its {window_s:g} s mean loss {100 * mean:.1f} % of thrust passed its own calibrated "
                f"limit {100 * limit:.1f} % (one-sided: it needs more command than its healthy share)"]}


def evidence_line(peaks: dict, limits: dict, window_s: float) -> str:
    """Every motor's own evidence over the flight in one sentence, strongest first."""
    ranked = sorted(peaks, key=lambda c: -peaks[c][0])
    parts = [f"motor {c} {peaks[c][0]:.2f}" + (f" at {peaks[c][1]:.1f} s" if peaks[c][1] is not None else "")
             + f" (limit {100 * limits[c]:.1f} % of thrust)" for c in ranked]
    return (f"motors' own evidence (one-sided: only a motor needing more command counts), the peak of its {window_s:g} s "
            "mean loss over its own calibrated limit: " + ", ".join(parts))


def likeliest(peaks: dict, motors: dict | None, window_s: float) -> str | None:
    """The motor of the strongest own evidence with its uncertainty, in one sentence (None without per-motor
    calibrations): its peak mean loss, how many healthy spreads above its healthy mean that is (the
    spread a new flight's window shows, `calibrate_motors`), against the z the budget needs to name it, and
    the chance a window of healthy flight reaches it (one-sided normal tail)."""

    cal = {int(c): r for c, r in (motors or {}).items()}
    if not peaks or not cal:
        return None
    c = max(peaks, key=lambda m: peaks[m][0])
    r = cal.get(c)
    if r is None:
        return None
    spread = float(np.sqrt(r["within_sd"] ** 2 + r["between_sd"] ** 2 * (1.0 + 1.0 / max(r.get("n_flights", 1), 1))))
    if not spread > 0:
        return None
    loss = peaks[c][0] * r["limit"]
    z = (loss - r["mean"]) / spread
    return (f"the likeliest motor is {c}: its {window_s:g} s mean loss peaked at {100 * loss:.1f} % of thrust, "
            f"{z:.1f} healthy spreads ({100 * spread:.1f} %) above its healthy mean {100 * r['mean']:.1f} % (a healthy "
            f"window exceeds that with probability {float(normal_tail(z)):.2g}); naming it at the budget needs "
            f"{r['z']:.1f}")


def disagreement(episodes) -> str | None:
    """A sentence when the episodes' explanations name different motors, else None."""
    named = [(e.rule, e.start_s, tuple((e.explanation or {}).get("components", []))) for e in episodes]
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


def name_motors(verdict, peaks: dict, limits: dict, window_s, calibrated: bool, motor_names, motors=None):
    """`verdict` (a `Verdict`) with its motors named from the flight's strongest calibrated evidence
    (module docstring); the episodes keep their own explanations. `peaks`: motor -> (the peak of its
    own mean over its limit, when) from the motor rule; empty without per-motor limits. `motors`: the
    calibration's per-motor entries (`calibrate_motors`), for the likeliest motor's uncertainty."""
    lines = list(verdict.evidence)
    lost = verdict.loss_of_control
    over = sorted((c for c, (p, _) in peaks.items() if p > 1.0), key=lambda c: -peaks[c][0]) if calibrated else []
    likely = likeliest(peaks, motors, window_s) if calibrated else None
    if peaks and calibrated:
        lines.append(evidence_line(peaks, limits, window_s))
        if likely and not over:
            lines.append(likely)
    motors = None
    if verdict.first_rule == "plausibility":
        pass  # signals no vehicle produces explain the verdict (`judge`): what the statistics read is set aside
    elif over:
        motors = over[:1]
        if len(over) > 1:
            lines.append("also over their own limits: " + ", ".join(f"motor {c}" for c in over[1:]))
    elif lost is not None and (lost.components or not calibrated):
        motors = list(lost.components)
    elif lost is not None:  # calibrated, nothing pinned: the strongest calibrated episode that named motors
        named = [e for e in verdict.episodes if e.rule != "loss of control" and (e.explanation or {}).get("components")]
        motors = list(max(named, key=lambda e: e.peak).explanation["components"]) if named else []
    elif verdict.status == "fault" and peaks:
        first = next((e for e in verdict.episodes if e.rule != "loss of control"), None)
        largest = max(peaks, key=lambda c: peaks[c][0])
        verdict.status = "inconclusive"
        verdict.reason = (
            "the flight departs from the healthy flights (" + (f"the {first.rule} rule from {first.start_s:.1f} s, "
                                                              if first else "")
            + f"most in {departed(first.explanation if first else None)}) but no motor's own evidence passes its "
            f"calibrated limit (the largest, motor {largest}, {peaks[largest][0]:.2f} x): a departure (a heading or "
            "trim offset, every motor's trim changed together, a manoeuvre the model never saw), not a motor fault"
            + (f"; {likely}" if likely else ""))
        motors = []
    elif not calibrated:
        motors = []
    if motors is not None:
        verdict.components = motors
        verdict.component_type = "motor" if motors else "none"
        verdict.component_names = [f"{motor_names[c - 1]} motor ({c})" for c in motors]
    split = disagreement(verdict.episodes)
    if split:
        lines.append(split)
    verdict.evidence = lines
    return verdict
