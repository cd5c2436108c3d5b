"""What a flight model says about its own training flights: one rate, the unusual flight left out, and
the calibration in sentences.

- **One rate**: training logs of different rates are resampled to the lowest (`FlightLog.resampled`),
  with a note, rather than refused; a model's persistence and windows are in samples of one rate.
- **One vehicle**: training logs of different autopilots are said to be of different vehicles (a note,
  and the reason beside a fit that fails on them).
- **Unusual flights**: before its limits are trusted, every training flight is scored by monitors of
  the others (`quadfdd.fdd.budget.between_flights`). A flight the others call unusual is named with its evidence
  (the stage, how far its statistic rose, the variables whose mean moved most) and, unless the model
  keeps it (``keep_unusual=True``, ``--keep-unusual``), the model is fitted again without it: one flight
  never sets the limits. Only a minority is ever left out.
"""

from __future__ import annotations

import numpy as np


def one_rate(logs) -> tuple[list, list[str]]:
    """`logs` at one rate, the lowest of theirs (each faster log resampled), and the notes saying so."""
    rates = [float(log.meta["rate_hz"]) for log in logs]
    low = min(rates)
    if all(r == low for r in rates):
        return list(logs), []
    out = [log if r == low else log.resampled(low) for log, r in zip(logs, rates)]
    note = (f"the training logs differ in rate ({', '.join(f'{r:g}' for r in sorted(set(rates)))} Hz): each was "
            f"resampled to the lowest, {low:g} Hz (read them at one rate with --rate / rate_hz= to choose another); "
            f"logs scored with this model are read at {low:g} Hz")
    return out, [note]


#: the autopilot a log format belongs to (a tlog may come from either: not told)
AUTOPILOT_OF_FORMAT = {"ulog": "PX4", "dataflash": "ArduPilot"}


def mixed_vehicles(logs) -> list[str]:
    """A note when the training logs come from different autopilots, so from different vehicles: a model is
    one vehicle's, and its limits would hold the difference between them."""
    by: dict[str, list[str]] = {}
    for log in logs:
        autopilot = AUTOPILOT_OF_FORMAT.get(str(log.meta.get("format")))
        if autopilot is not None:
            by.setdefault(autopilot, []).append(str(log.meta.get("source")))
    if len(by) < 2:
        return []
    which = "; ".join(f"{a}: {', '.join(sources)}" for a, sources in sorted(by.items()))
    return [f"the training logs come from different autopilots ({which}), so from different vehicles: a model is "
            "one vehicle's; train it on healthy flights of the vehicle it scores"]


def unusual(calibration: dict, n_flights: int) -> list[int]:
    """The training flights (indices) the others call unusual, when they are a minority; else none."""
    odd = list((calibration or {}).get("between_flights", {}).get("unusual", []))
    return odd if 2 * len(odd) < n_flights else []


def unusual_notes(calibration: dict, sources: list[str], kept: bool) -> list[str]:
    """One sentence per unusual training flight: its evidence and what the model did with it."""
    bf = (calibration or {}).get("between_flights", {})
    odd = list(bf.get("unusual", []))
    out = []
    minority = 2 * len(odd) < len(sources)
    for f in odd:
        ev = bf["evidence"][str(f)]
        stages = "; ".join(f"the {s} statistic {np.exp(b):.1f} x the level it has on flights in training "
                           f"({np.exp(bf['stages'][s]['mean']):.1f} x on the others)" for s, b in ev["offsets"].items())
        moved = ", ".join(f"{v['name']} {v['z']:+.1f}" for v in ev["variables"])
        what = ("kept in the model and its limits (keep_unusual)" if kept else
                "left out of the model and its limits (--keep-unusual keeps it)" if minority else
                "kept: the unusual flights are not a minority, so nothing tells which flights are usual")
        out.append(f"training flight {sources[f]} is unusual: scored by a model of the other training flights, "
                   f"{stages}; the means that moved most (in the others' standard deviations): {moved}; {what}")
    return out


def calibration_notes(fdd, healthy_s: float, n_logs: int, block_s: float) -> list[str]:
    """The calibration of a fitted flight pipeline `fdd` in sentences (budget, limits, what they rest on)."""
    cal, notes = fdd.calibration_, []
    if cal.get("scale") is not None:
        rules = cal.get("rules", {})
        parts = []
        for name, what in (("fast", "detection limits"), ("slow", f"the {cal.get('slow_s', 0):g} s mean's limit"),
                           ("motor", "motor-stage limits")):
            r = rules.get(name)
            if r and r.get("scale") is not None:
                lo, hi = r.get("scale_interval", [r["scale"], r["scale"]])
                parts.append(f"{what} x {r['scale']:.2f} (point {r.get('scale_point', r['scale']):.2f}, "
                             f"bootstrap 5-95 % {lo:.2f}-{hi:.2f})")
        motors = cal.get("motors") or {}
        if motors:
            window = next(iter(motors.values())).get("window_s", cal.get("slow_s", 0))
            parts.append(f"each motor's own {window:g} s mean loss (the motor rule) below " + ", ".join(
                f"{100 * m['limit']:.1f} %" + f" (motor {c})" for c, m in sorted(motors.items(), key=lambda kv: int(kv[0]))))
        notes.append(f"false-alarm budget {cal['budget']:g} per flight-minute, {cal.get('budget_share', 0):.3g} to "
                     f"each rule, calibrated on {cal['n_groups']} held-out blocks of {block_s:g} s "
                     f"({healthy_s:.0f} s of steady healthy flight in {n_logs} log(s)): " + "; ".join(parts))
        notes.append(f"the budget's tail is modelled (an AR model of the held-out statistic, simulated) from "
                     f"{cal.get('held_out_minutes', 0):.1f} held-out minutes; counting it would need about "
                     f"{cal.get('minutes_to_count', 0):.0f} minutes of healthy flight")
        notes.append(_between_note(cal) if cal.get("held_out_across_flights") else
                     "trained on one flight: each held-out block was scored by monitors fitted on the rest of the "
                     "same flight, so flight-to-flight differences (battery, load, wind) are not in the limits; "
                     "train on two healthy flights or more")
    elif cal.get("status") == "inconclusive":
        notes.append(f"false-alarm budget not calibrated ({healthy_s:.0f} s of steady healthy flight in "
                     f"{n_logs} log(s)): {cal['reason']}")
    for stage, why in fdd.skipped_.items():
        notes.append(f"{stage} stage absent: {why}")
    notes += [f"{stage} stage uses the {how} variables ({', '.join(fdd.variables_[stage])})"
              for stage, how in fdd.fine_used_.items()]
    return notes


def _between_note(cal: dict) -> str:
    stages = cal.get("between_flights", {}).get("stages", {})
    parts = [f"{s} x {np.exp(m['mean']):.2f} (spread x {np.exp(m['spread']):.2f})" for s, m in stages.items()]
    return ("each block was scored by monitors fitted on the other rows and by monitors of the other training flights "
            "only: the limits hold the flight-to-flight difference, modelled as a new flight's rise of the statistic "
            "over the training flights' (" + ", ".join(parts) + "; the usual flights' mean and spread, never below "
            "what the offsets' own measurement error allows)")
