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
- **Persistence** (`persistent`, `level_limit`): a window over its limit names its motor in the verdict
  only when the motor's level from that passing to the end of the flight (once it spans
  `LEVEL_MIN_WINDOWS` windows) also lies beyond what a healthy flight's stretch that long shows: a
  cut propeller keeps its motor loaded, a stretch of flight that loads one motor for a while (another
  session's trim, a gust) does not. The level's spread keeps the whole flight-to-flight term, its
  quantile is a Student t whose degrees of freedom count the flights (`LEVEL_PRIOR_DF`).
- **Verdict** (`name_motors`): the motor of the strongest persistent own evidence over its limit; else a loss of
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
from quadfdd.monitoring.limits import chi2_quantile, normal_quantile, normal_tail, t_quantile, t_tail

#: detection variables named in a departure's reason
DEPARTED_VARIABLES = 3


#: the between-flight spread used is the upper confidence bound of the flights' spread at this level (one-sided
#: chi-square; None: the point estimate)
SPREAD_BOUND = None


#: window (s) of each motor's trailing mean loss; None: the slow rule's window (`benchmarks/flight_subsets.py
#: --sensitivity` prints the verdicts of every training subset against it)
MOTOR_WINDOW_S = None


#: how many flights' worth of knowledge the between-flight spread's physical floor counts for in the level test
#: (`level_limit`; None: known exactly, a normal quantile). Chosen by `benchmarks/flight_subsets.py --sensitivity`
#: (every training subset scoring every flight it was not trained on), which prints the verdicts against it
LEVEL_PRIOR_DF = 8.0

#: a motor's level can veto its naming once it spans this many windows (the one that passed and what followed)
LEVEL_MIN_WINDOWS = 2
#: the columns of the scorer's per-rule peaks (`FlightRules.peaks`) that keep a motor's level: when its mean
#: first passed its limit, the sum and the count of its mean since; then the sum and count over the flight
LEVEL_SLOTS = (2, 3, 4)
FLIGHT_SLOTS = (5, 6)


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
    ``between_sd`` (flight means, at least their standard error and `within_sd`), ``z``, and
    ``flight_means`` (flight id -> the mean of its blocks' means)."""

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
        # the block means about their flights' are known to blocks − flights degrees of freedom (`level_limit`)
        out[c] = {"limit": mean + z * spread, "mean": mean, "within_sd": within_sd, "between_sd": between_sd,
                  "z": z, "n_flights": n, "window_s": float(window_s), "within_df": max(len(within) - len(means), 1),
                  "share_per_minute": share / max(len(groups), 1),
                  "flight_means": {str(f): float(np.mean(vs)) for f, vs in means.items()}}
    return out


def level_spread(r: dict, stretch_s: float) -> tuple[float, float]:
    """(spread, degrees of freedom) of a healthy flight's level over a stretch of `stretch_s` s (`level_limit`)."""
    n = max(int(r.get("n_flights", 1)), 1)
    w = float(r.get("window_s", 5.0))
    a = r["within_sd"] ** 2 * min(1.0, w / max(float(stretch_s), 1e-9))
    b = r["between_sd"] ** 2 * (1.0 + 1.0 / n)
    prior = np.inf if LEVEL_PRIOR_DF is None else float(LEVEL_PRIOR_DF)
    nu_w, nu_b = float(r.get("within_df", 1e6)), prior + n - 1
    nu = (a + b) ** 2 / max(a ** 2 / nu_w + b ** 2 / nu_b, 1e-300)
    return float(np.sqrt(a + b)), max(float(nu), 1.0)


def level_limit(r: dict, stretch_s: float, flight_s: float, spread: tuple | None = None) -> tuple[float, float, float]:
    """(limit, its spread, its quantile) of a motor's *level*: the mean of its own loss over a stretch of
    `stretch_s` seconds of a flight of `flight_s` scored seconds, from its calibration entry `r`
    (`calibrate_motors`).

    A healthy flight's level over a stretch of T s lies about the healthy mean with the spread
    √(σ_w² min(1, w/T) + τ²(1 + 1/N)): the window's within-flight spread σ_w shrinks as the stretch grows
    (blocks of one flight averaged), the flight-to-flight offset τ does not. Its one-sided quantile is a
    Student t at the motor's share of the budget over the flight (one test per motor and flight), its
    degrees of freedom by Welch-Satterthwaite from what each spread is known to: σ_w to the blocks'
    (blocks − flights), τ to N − 1 plus `LEVEL_PRIOR_DF`, the weight of its physical floor (two flights
    differ at least as much as two stretches of one flight) counted in flights. With few flights the
    flight-to-flight spread is barely known, and the level asks more than a normal quantile would. `spread`:
    `level_spread` of `r` over `stretch_s` when the caller has it already."""
    spread, nu = level_spread(r, stretch_s) if spread is None else spread
    share = float(r.get("share_per_minute", 0.0)) * max(float(flight_s), 0.0) / 60.0
    q = float(t_quantile(1.0 - min(max(share, 1e-12), 0.5), nu))
    return r["mean"] + q * spread, spread, q


def flight_level(level: float, r: dict, flight_s: float) -> dict | None:
    """Where a motor's `level` over the whole scored flight (`flight_s` s) lies among healthy flights' levels,
    from its calibration entry `r`: ``level``, ``spread`` (`level_spread`), ``level_spreads`` (its distance
    over the healthy mean in those spreads), ``healthy_probability`` (the chance a healthy flight's level
    reaches it: Student t, ``df`` degrees of freedom), and the ``limit`` and quantile ``t`` naming needs
    (`level_limit`). None without a calibrated spread."""
    if "share_per_minute" not in r or not flight_s > 0:
        return None
    spread, nu = level_spread(r, flight_s)
    if not spread > 0:
        return None
    z = (level - r["mean"]) / spread
    lim, _, q = level_limit(r, flight_s, flight_s, (spread, nu))
    return {"level": float(level), "spread": spread, "level_spreads": float(z), "healthy_probability": float(t_tail(z, nu)),
            "df": float(nu), "limit": float(lim), "t": float(q)}


def flight_level_line(c: int, f: dict | None, flight_s: float) -> str | None:
    """The uncertainty of motor `c`'s level over the whole scored flight (`flight_s` s) from its `flight_level`
    `f`: how many healthy level spreads over its healthy mean, the chance a healthy flight's level reaches it,
    and the level naming would need."""
    if f is None:
        return None
    return (f"its level over the {flight_s:.0f} s scored, {100 * f['level']:.1f} % of thrust, is {f['level_spreads']:.1f} "
            f"healthy level spreads ({100 * f['spread']:.1f} %) over its healthy mean: a healthy flight's level reaches "
            f"that with probability {f['healthy_probability']:.2g} (Student t, {f['df']:.0f} degrees of freedom); naming "
            f"it on its level needs {100 * f['limit']:.1f} % (t {f['t']:.1f})")


def flight_levels_of(flight_levels: dict | None, motors: dict | None, flight_s: float | None) -> dict:
    """Motor -> its `flight_level` (None where it has none) for every motor of `flight_levels` (motor -> its
    mean loss over the `flight_s` s scored) with a calibration entry in `motors`; each motor's spread is
    computed once."""
    cal = {int(c): r for c, r in (motors or {}).items()}
    if not flight_levels or not cal or not flight_s:
        return {}
    levels = {int(m): float(v) for m, v in flight_levels.items()}
    return {c: flight_level(levels[c], cal[c], float(flight_s)) for c in sorted(levels) if c in cal}


def likeliest_motor(flight_levels: dict | None, motors: dict | None, flight_s: float | None,
                    levels_of: dict | None = None) -> dict | None:
    """The verdict's ``likeliest``: the motor whose level over the flight lies most healthy level spreads over
    its healthy mean (`flight_level`), with that distance and the chance a healthy flight's level reaches it,
    and every motor's the same (``motors``). None without the levels or the calibration's entries.
    `levels_of`: `flight_levels_of` of the same arguments when the caller has it already."""
    levels_of = flight_levels_of(flight_levels, motors, flight_s) if levels_of is None else levels_of
    each = []
    for c, f in levels_of.items():
        if f is not None and np.isfinite(f["level_spreads"]):
            each.append({"motor": c, "level": f["level"], "level_spreads": f["level_spreads"],
                         "healthy_probability": f["healthy_probability"], "level_limit": f["limit"]})
    if not each:
        return None
    best = max(each, key=lambda e: e["level_spreads"])
    return {**best, "motors": each}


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


def likeliest(peaks: dict, motors: dict | None, window_s: float, flight_levels: dict | None = None,
              flight_s: float | None = None, levels_of: dict | None = None) -> str | None:
    """The motor of the strongest own evidence with its uncertainty, in one sentence (None without per-motor
    calibrations): its peak mean loss, how many healthy spreads above its healthy mean that is (the
    spread a new flight's window shows, `calibrate_motors`), against the z the budget needs to name it, and
    the chance a window of healthy flight reaches it (one-sided normal tail); with `flight_levels` (motor ->
    its mean loss over the `flight_s` s scored) the same for its level over the flight (`flight_level_line`;
    `levels_of`: their `flight_levels_of`, when the caller has it already)."""

    cal = {int(c): r for c, r in (motors or {}).items()}
    if not peaks or not cal:
        return None
    c = max(peaks, key=lambda m: peaks[m][0])
    r = cal.get(c)
    if r is None:
        return None
    spread = level_spread(r, float(r.get("window_s", 5.0)))[0]  # a stretch of one window: the limit's spread
    if not spread > 0:
        return None
    loss = peaks[c][0] * r["limit"]
    z = (loss - r["mean"]) / spread
    return (f"the likeliest motor is {c}: its {window_s:g} s mean loss peaked at {100 * loss:.1f} % of thrust, "
            f"{z:.1f} healthy spreads ({100 * spread:.1f} %) above its healthy mean {100 * r['mean']:.1f} % (a healthy "
            f"window exceeds that with probability {float(normal_tail(z)):.2g}); naming it at the budget needs "
            f"{r['z']:.1f}") + (f"; {extra}" if (extra := flight_level_line(c, _level_of(c, r, flight_levels, flight_s,
                                                                                    levels_of), flight_s)) else "")


def _level_of(c: int, r: dict, flight_levels, flight_s, levels_of) -> dict | None:
    """Motor `c`'s `flight_level` (calibration entry `r`), from `levels_of` when given."""
    if not flight_levels or c not in flight_levels or not flight_s:
        return None
    return levels_of[c] if levels_of is not None and c in levels_of else flight_level(flight_levels[c], r, flight_s)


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


def persistent(levels: dict | None, motors: dict | None, span: tuple | None) -> dict:
    """Motor -> (its level, the stretch s, the level's limit, its quantile, passed) for every motor whose
    trailing mean passed its limit, against `level_limit`. `levels`: motor -> (the mean of its trailing mean
    since it first passed, when it first passed; `FlightRules.motor_levels`); `span`: the scored flight's
    (first, last) time. The stretch runs from a window before the first passing to the last time. Empty
    without levels or the calibration's entries of a model that has them."""
    cal = {int(c): r for c, r in (motors or {}).items() if "share_per_minute" in r}
    out = {}
    if span is None or span[0] is None or span[1] is None:
        return out
    flight_s = float(span[1]) - float(span[0])
    for c, (level, first) in (levels or {}).items():
        r = cal.get(int(c))
        if r is None:
            continue
        stretch = float(span[1]) - float(first) + float(r.get("window_s", 5.0))
        if stretch < LEVEL_MIN_WINDOWS * float(r.get("window_s", 5.0)):  # no time yet to show it persists
            continue
        lim, _, q = level_limit(r, stretch, max(float(flight_s), stretch))
        out[int(c)] = (level, stretch, lim, q, level > lim)
    return out


def level_line(c: int, entry: tuple) -> str:
    level, stretch, lim, q, passed = entry
    return (f"motor {c}: its mean loss from its first passing to the end of the flight, {100 * level:.1f} % of thrust "
            f"over {stretch:.0f} s, {'passes' if passed else 'stays below'} the level a healthy flight's stretch that "
            f"long reaches at the budget ({100 * lim:.1f} %, t quantile {q:.1f})"
            + ("" if passed else ": a passing stretch, not a persistent loss"))


def name_motors(verdict, peaks: dict, limits: dict, window_s, calibrated: bool, motor_names, motors=None,
                levels=None, span=None, flight_levels=None):
    """`verdict` (a `Verdict`) with its motors named from the flight's strongest calibrated evidence
    (module docstring); the episodes keep their own explanations. `peaks`: motor -> (the peak of its
    own mean over its limit, when) from the motor rule; empty without per-motor limits. `motors`: the
    calibration's per-motor entries (`calibrate_motors`), for the likeliest motor's uncertainty.
    `levels` (`FlightRules.motor_levels`) and `span` (the scored flight's first and last time): a motor whose
    mean passed its limit is named only when its level since then is persistent (`persistent`);
    `flight_levels` (`FlightRules.motor_flight_levels`) states the likeliest motor's level over the flight, in
    the evidence and in ``verdict.likeliest`` (`likeliest_motor`), named or not."""
    lines = list(verdict.evidence)
    lost = verdict.loss_of_control
    cal_motors = motors
    over = sorted((c for c, (p, _) in peaks.items() if p > 1.0), key=lambda c: -peaks[c][0]) if calibrated else []
    held = persistent(levels, motors, span) if calibrated else {}
    for c in [c for c in over if c in held]:
        lines.append(level_line(c, held[c]))
    over = [c for c in over if c not in held or held[c][4]]
    flight_s = None if span is None or span[0] is None or span[1] is None else float(span[1]) - float(span[0])
    levels_of = flight_levels_of(flight_levels, motors, flight_s) if calibrated else {}
    likely = likeliest(peaks, motors, window_s, flight_levels, flight_s, levels_of) if calibrated else None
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
            f"calibrated limit persistently (the largest, motor {largest}, {peaks[largest][0]:.2f} x"
            + (f", its level {held[largest][0] / held[largest][2]:.2f} x its level's limit" if largest in held else "")
            + "): a departure (a heading or trim offset, every motor's trim changed together, a manoeuvre the model "
            "never saw, a stretch of flight loading one motor), not a motor fault"
            + (f"; {likely}" if likely else ""))
        motors = []
    elif not calibrated:
        motors = []
    verdict.likeliest = likeliest_motor(flight_levels, cal_motors, flight_s, levels_of) if calibrated else None
    if motors is not None:
        verdict.components = motors
        verdict.component_type = "motor" if motors else "none"
        verdict.component_names = [f"{motor_names[c - 1]} motor ({c})" for c in motors]
    split = disagreement(verdict.episodes)
    if split:
        lines.append(split)
    verdict.evidence = lines
    return verdict
