"""The paper's Figs. 4–23, one row each: what the paper's chart shows, and whether a diagnosed run agrees.

Each figure is a claim about one statistic or one contribution plot of Fault A (Figs. 4–13) or Fault
B (Figs. 14–23), paper Section 5.3. `measure_run` reads one diagnosed run (a `Diagnosis` of the
`paper` method) and says, per figure, whether the run agrees and the numbers behind it; `figure_rows`
pools such records (one seed in `quadfdd reproduce`, ten in `benchmarks/paper_figures.py`) into the
share of runs agreeing with its 95 % interval, ✓ when at least `AGREE` of the runs agree, and for a ✗
the physical reason with the measured number.

A statistic "exceeds its limit" when `persistence` consecutive samples are over it from the detection
alarm on (the alarm rule of every stage); "at the beginning" means within the first `START_S`
seconds. A contribution plot's answer is the channel the variable type ranks first
(`Diagnosis.channel_by_type`); the fine plot's answer is the named component set.
"""

from __future__ import annotations

import numpy as np

from quadfdd.fdd.rules import first_persistent, persistent_peak

#: a figure is reproduced (✓) when at least this share of the runs agree
AGREE = 0.9
#: "detected at the beginning": a persistent alarm of the statistic within this many seconds
START_S = 0.5

#: figure -> (fault, what the paper's chart shows, kind, stage or variable type, statistic or answer)
FIGURES = {
    4: ("A", "detection SPE exceeds its limit from the start", "start", "detection", "spe"),
    5: ("A", "detection T² exceeds its limit from the start", "start", "detection", "t2"),
    6: ("A", "attitude-angle contributions rank roll first", "type", "angles", ["roll"]),
    7: ("A", "aerodynamic-torque contributions rank roll first", "type", "tau_a", ["roll"]),
    8: ("A", "body-gyroscopic contributions rank roll first", "type", "tau_b", ["roll"]),
    9: ("A", "motor-voltage SPE stays inside its limit", "inside", "motor", "spe"),
    10: ("A", "motor-voltage T² stays inside its limit", "inside", "motor", "t2"),
    11: ("A", "rotor SPE exceeds its limit", "exceeds", "rotor", "spe"),
    12: ("A", "rotor T² exceeds its limit", "exceeds", "rotor", "t2"),
    13: ("A", "rotor contributions name the front and back rotors (1, 3)", "names", "rotor", [1, 3]),
    14: ("B", "detection SPE exceeds its limit from the start", "start", "detection", "spe"),
    15: ("B", "detection T² exceeds its limit from the start", "start", "detection", "t2"),
    16: ("B", "attitude-angle contributions rank roll or pitch above yaw", "type", "angles", ["roll", "pitch"]),
    17: ("B", "aerodynamic-torque contributions rank roll or pitch above yaw", "type", "tau_a", ["roll", "pitch"]),
    18: ("B", "body-gyroscopic contributions rank yaw first", "type", "tau_b", ["yaw"]),
    19: ("B", "motor-voltage SPE exceeds its limit", "exceeds", "motor", "spe"),
    20: ("B", "motor-voltage T² exceeds its limit", "exceeds", "motor", "t2"),
    21: ("B", "rotor SPE stays inside its limit", "inside", "rotor", "spe"),
    22: ("B", "rotor T² stays inside its limit", "inside", "rotor", "t2"),
    23: ("B", "motor contributions name the front and left motors (1, 4)", "names", "motor", [1, 4]),
}


def _persistent(values, limit, persistence: int, start: int) -> int | None:
    """First sample (from `start` on) where `persistence` consecutive values exceed `limit`, or None."""
    first = first_persistent(np.asarray(values, dtype=float)[start:] > limit, persistence)
    return None if first is None else first + start


NAME = {"t2": "T²", "spe": "SPE"}


def _peak(stage, statistic: str, persistence: int, start: int) -> float:
    """The persistent peak from `start` on: the largest r that `persistence` consecutive samples of the
    statistic exceed r x its limit (above 1: the statistic raises an alarm; nan without a residual space)."""
    values = np.asarray(stage.t2 if statistic == "t2" else stage.spe, dtype=float)[start:]
    limit = stage.t2_limit if statistic == "t2" else stage.spe_limit
    if limit <= 0 or len(values) < persistence:
        return float("nan")
    return persistent_peak(values / limit, persistence)


def measure_run(diag, persistence: int = 3, dt: float = 0.02) -> dict:
    """{figure: {"ok": bool, ...numbers}} of one diagnosed run of the figure's fault (`dt`: sample period, s)."""
    out = {}
    start = diag.first_alarm or 0
    for fig, (fault, _, kind, where, what) in FIGURES.items():
        if diag.label != fault:
            continue
        rec: dict = {"ok": False, "persistence": persistence}
        stage = diag.stages.get(where) if kind in ("start", "inside", "exceeds") else None
        if kind == "start" and stage is not None:
            values = stage.t2 if what == "t2" else stage.spe
            limit = stage.t2_limit if what == "t2" else stage.spe_limit
            first = _persistent(values, limit, persistence, 0)
            rec.update(ok=first is not None and first * dt <= START_S, first_s=None if first is None else first * dt,
                       ratio=_peak(stage, what, persistence, 0))
        elif kind in ("inside", "exceeds") and stage is not None:
            values = stage.t2 if what == "t2" else stage.spe
            limit = stage.t2_limit if what == "t2" else stage.spe_limit
            alarmed = limit > 0 and _persistent(values, limit, persistence, start) is not None
            rec.update(ok=alarmed if kind == "exceeds" else not alarmed, ratio=_peak(stage, what, persistence, start),
                       run_ratio=(stage.run_t2 / stage.run_t2_limit) if stage.run_t2 is not None else None)
        elif kind == "inside":  # no fine stage scored: an undetected run leaves every fine statistic inside
            rec.update(ok=not diag.detected)
        elif kind == "type":
            top = diag.channel_by_type.get(where)
            rec.update(ok=top in what, top=top, offsets=dict(diag.angle_offsets))
        elif kind == "names":
            rec.update(ok=diag.component_type == where and sorted(diag.components) == what,
                       named=sorted(diag.components), type=diag.component_type)
        out[fig] = rec
    return out


def _median(records, key):
    vals = [r[key] for r in records if r.get(key) is not None and np.isfinite(r[key])]
    return float(np.median(vals)) if vals else float("nan")


def _mode(records, key):
    vals = [str(r.get(key)) for r in records]
    return max(sorted(set(vals)), key=vals.count) if vals else "-"


def reason(fig: int, records: list[dict], context: dict) -> str:
    """The physical reason, with its measured number, why runs disagree with figure `fig`."""
    fault, _, kind, where, what = FIGURES[fig]
    if kind == "start":
        return (f"the {NAME[what]} of the detection stage peaks at a median {_median(records, 'ratio'):.2f} x its "
                f"limit over {records[0]['persistence']} consecutive samples; the other statistic carries the alarm")
    if kind == "type" and where == "tau_b":
        if not context.get("tau_b"):
            return ("no body gyroscopic torque is monitored: " + context.get("tau_b_why", "the stage has none"))
        if "yaw" in what:
            return (f"Jxx - Jyy = {context['jxx']:.4f} - {context['jyy']:.4f} = {context['jxx'] - context['jyy']:.4f}"
                    " kg·m² (Table 5): the yaw body term (Jxx - Jyy)·θ'·φ' is identically zero and is not "
                    f"monitored; the plot ranks {_mode(records, 'top')} first")
        return f"the body gyroscopic torques rank {_mode(records, 'top')} first (mode over the runs)"
    if kind == "type":
        offsets = [r["offsets"] for r in records if r.get("offsets")]
        med = {ch: float(np.median([o[ch] for o in offsets])) for ch in ("yaw", "pitch", "roll")} if offsets else {}
        detail = ", ".join(f"{ch} {v:+.1f}" for ch, v in med.items())
        why = (" (broken blades on the co-rotating pair 1, 3 lose drag: a yaw torque; roll sees only the "
               "difference of the two losses)" if fault == "A" else
               " (the weak front and left motors tilt roll and pitch; the loop's yaw correction moves the "
               "commanded voltages)")
        return (f"the plot ranks {_mode(records, 'top')} first; median mean angle offsets from healthy: {detail} "
                f"healthy std{why}")
    if kind in ("inside", "exceeds"):
        run = _median(records, "run_ratio")
        verb = "stays inside" if kind == "exceeds" else "exceeds"
        extra = (f"; its run means sit at {run:.3g} x their run-level limit" if np.isfinite(run) else "")
        if where == "motor" and fault == "A":
            why = " (the loop raises the commanded voltages of the damaged rotors 1 and 3 to hold roll and yaw)"
        elif where == "rotor" and fault == "B":
            why = (" (the momenta h_i = Jr·Omega_i follow the rotor speeds: the weak drives slow rotors 1 and 4, and "
                   "the loop's response moves all four)")
        elif where == "motor":
            why = (" (the loop's correction of the weak drives is a fraction of the commanded voltages' "
                   "sample-to-sample spread)")
        else:  # the rotor T² of Fault A (its SPE exceeds in every run: the Fig. 11 row)
            why = " (the damaged rotors' shift lies mostly outside the retained components, where the SPE sees it)"
        return (f"the {where} {NAME[what]} {verb}: its persistent peak is a median {_median(records, 'ratio'):.2f} x "
                f"its limit{extra}{why}")
    return f"the method names {_mode(records, 'named')} ({_mode(records, 'type')}) most often"


def figure_rows(records: list[dict], context: dict) -> list[dict]:
    """One row per figure from per-run records ({figure: measure_run's entry}, one dict per run).

    `context`: {"jxx", "jyy": Table 5's inertias; "tau_b": whether the coarse stage monitors body
    gyroscopic torques, "tau_b_why": why not}.
    """
    from quadfdd.fdd.budget.peak_limits import binomial_interval

    rows = []
    for fig, (fault, claim, *_rest) in FIGURES.items():
        recs = [r[fig] for r in records if fig in r]
        n, k = len(recs), sum(bool(r["ok"]) for r in recs)
        if not n:
            continue
        lo, hi = binomial_interval(k, n)
        ok = k / n >= AGREE
        rows.append({"figure": f"Fig. {fig}", "fault": fault, "paper": claim,
                     "runs agreeing [95 %]": f"{k / n:.2f} [{lo:.2f}, {hi:.2f}] of {n}", "reproduced": "✓" if ok else "✗",
                     "why not": "" if ok else reason(fig, [r for r in recs if not r["ok"]], context)})
    return rows


def context_of(fdd) -> dict:
    """The `figure_rows` context of a fitted `paper` pipeline."""
    coarse = fdd.variables_.get("coarse", [])
    left_out = getattr(fdd.secondary_, "constant_", {})  # the hybrid model's constant term models
    why = "; ".join(f"{k} left out, {v}" for k, v in left_out.items() if k.startswith("tau_b"))
    jxx, jyy, _ = fdd.params_.airframe.inertia
    return {"jxx": float(jxx), "jyy": float(jyy),
            "tau_b": [v for v in coarse if v.startswith("tau_b")], "tau_b_why": why}
