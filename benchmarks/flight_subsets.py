"""Every ArduPilot log scored by models of every training subset of the shared healthy flights.

Run from the repository root (needs ../shared/data)::

    PYTHONPATH=src python benchmarks/flight_subsets.py            # the table and the counts
    PYTHONPATH=src python benchmarks/flight_subsets.py --edited   # also subsets with an edited flight
    PYTHONPATH=src python benchmarks/flight_subsets.py --readme README.md
    PYTHONPATH=src python benchmarks/flight_subsets.py --sensitivity --readme README.md

The subsets: every non-empty set of the healthy (``*_good_prop_*``) flights of the hover manoeuvre,
of the straight-line manoeuvre, and of their union (flights of both manoeuvres in one model). Each
model scores every ArduPilot log, its own training flights included (marked). A verdict is read as a
pilot reads it: a cut flight is *found* when ``fault``, *named alone* when the verdict names its motor
alone (motor 1: its mean command runs above the others on the 25 mm cuts; the 10 mm cut's motor is not
documented, so it counts as found, and its named motor is shown); a healthy flight not trained on is
*flagged* when ``fault``. ``--edited`` adds anomalous healthy flights made from a shared one (a heading
offset; all four motors' commands raised together), each beside the subsets it joins: the verdicts of
the others must not change when it joins (monotone in data, and one unusual flight must not set the
limits).
"""

from __future__ import annotations

import argparse
import itertools
import sys
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import flight_data as fd  # noqa: E402

GOOD = {"hover": ("hover_good_prop_1.BIN", "hover_good_prop_2.BIN"),
        "straight": ("straight_good_prop_1.BIN", "straight_good_prop_2.BIN")}
CUTS = ("hover_10mm_cut_1.BIN", "hover_25mm_cut_1.BIN", "straight_25mm_cut_1.BIN")
#: the documented motor of a cut (None: not documented)
CUT_MOTOR = {"hover_10mm_cut_1.BIN": None, "hover_25mm_cut_1.BIN": (1,), "straight_25mm_cut_1.BIN": (1,)}


def manoeuvre(name: str) -> str:
    return name.split("_", 1)[0]


def training_subsets(names=None) -> list[tuple[str, tuple[str, ...]]]:
    """(kind, subset) for every non-empty subset of the healthy flights of each manoeuvre, then of their
    union (the subsets holding both manoeuvres only: the others are already listed)."""
    out = []
    for m, good in GOOD.items():
        have = [g for g in good if names is None or g in names]
        for k in range(1, len(have) + 1):
            out += [(m, s) for s in itertools.combinations(have, k)]
    every = [g for m in GOOD for g in GOOD[m] if names is None or g in names]
    for k in range(2, len(every) + 1):
        out += [("union", s) for s in itertools.combinations(every, k) if len({manoeuvre(x) for x in s}) == 2]
    return out


@dataclass
class Scored:
    """One log scored by one model."""

    subset: tuple
    kind: str
    log: str
    trained_on: bool
    status: str
    motors: tuple
    rule: str | None
    reason: str = ""
    episodes: list = field(default_factory=list)
    strongest: tuple | None = None  # (motor, its own evidence over its limit): the strongest of the flight


def edited(log, how: str):
    """A healthy flight made unusual: ``"heading"`` (the heading error offset by 0.3 rad: an unusual
    setpoint logging or a compass offset) or ``"trim"`` (every motor's command 8 % higher: a heavier
    payload or another battery), as a new FlightLog."""
    from quadfdd.core import schema
    from quadfdd.logs.flight_log import FlightLog

    frame = log.frame.copy()
    if how == "heading":
        frame[schema.ANGLES[0]] = frame[schema.ANGLES[0]] + 0.3
    elif how == "trim":
        for v in schema.voltages(log.n_motors):
            frame[v] = frame[v] * 1.08
    else:
        raise ValueError(how)
    source = f"{Path(log.meta['source']).stem}_{how}.BIN"
    return FlightLog(frame, {**log.meta, "source": source}, log.airframe)


def score_subsets(logs: dict, subsets, options=None) -> tuple[list[Scored], dict]:
    """Every log of `logs` scored by a model of each subset: (records, subset -> (fast, slow, motor) limits
    and the model's notes)."""
    from quadfdd.flight.model import FlightFDD

    records, limits = [], {}
    for kind, subset in subsets:
        model = FlightFDD(**(options or {})).fit([logs[n] for n in subset])
        cal = model.fdd_.calibration_ or {}
        rules, motors = cal.get("rules", {}), cal.get("motors") or {}
        lim = {r: rules.get(r, {}).get("scale") for r in ("fast", "slow")}
        lim["motors"] = [motors[c]["limit"] for c in sorted(motors, key=int)]
        limits[subset] = (lim, model.notes_)
        for name, log in logs.items():
            s = model.diagnose(log)
            records.append(Scored(subset, kind, name, name in subset, s.status, tuple(s.components), s.first_rule,
                                  s.reason, [(e["rule"], tuple((e.get("explanation") or {}).get("components", [])))
                                             for e in s.episodes], strongest(s.evidence)))
    return records, limits


def strongest(evidence) -> tuple | None:
    """(motor, ratio) of the strongest own evidence in a verdict's evidence line (None without one)."""
    import re

    line = next((e for e in evidence if e.startswith("motors' own evidence")), None)
    m = re.search(r"calibrated limit: motor (\d+) ([0-9.]+)", line or "")
    likely = next((e for e in evidence if e.startswith("the likeliest motor")), "")
    z = re.search(r"(-?[0-9.]+) healthy spreads .*? at the budget needs ([0-9.]+)", likely)
    lv = re.search(r"is (-?[0-9.]+) healthy level spreads .* probability ([0-9.e-]+) ", likely)
    return (int(m.group(1)), float(m.group(2)), (float(z.group(1)), float(z.group(2))) if z else None,
            (float(lv.group(1)), float(lv.group(2))) if lv else None) if m else None


def smaller_cuts(records: list[Scored]) -> str:
    """Per cut, over the models of its manoeuvre: the verdicts, and the motor of the strongest own evidence
    with its range over those models (how far the cut's motor is from being named)."""
    out = []
    for cut in CUTS:
        rows = [r for r in records if r.log == cut and all(manoeuvre(n) == manoeuvre(cut) for n in r.subset)]
        if not rows:
            continue
        verdicts = ", ".join(f"{label(r.subset)}: {r.status}" + (f" {','.join(map(str, r.motors))}" if r.motors else "")
                             for r in rows)
        motors, zs, lv = {}, {}, {}
        for r in rows:
            if r.strongest:
                motors.setdefault(r.strongest[0], []).append(r.strongest[1])
                if r.strongest[2]:
                    zs.setdefault(r.strongest[0], []).append(r.strongest[2])
                if r.strongest[3]:
                    lv.setdefault(r.strongest[0], []).append(r.strongest[3])
        ev = "; ".join(f"motor {c} in {len(v)} of {len(rows)} models, {min(v):.2f}-{max(v):.2f} x its own limit"
                       + (f" ({min(z for z, _ in zs[c]):.1f}-{max(z for z, _ in zs[c]):.1f} healthy spreads over its "
                          f"healthy mean; naming needs {max(n for _, n in zs[c]):.1f})" if zs.get(c) else "")
                       + (f"; its level over the flight {min(z for z, _ in lv[c]):.1f}-{max(z for z, _ in lv[c]):.1f} "
                          f"healthy level spreads over its healthy mean, which a healthy flight's level reaches with "
                          f"probability {min(p for _, p in lv[c]):.2g}-{max(p for _, p in lv[c]):.2g}" if lv.get(c) else "")
                       for c, v in sorted(motors.items(), key=lambda kv: -len(kv[1])))
        out.append(f"- {cut} (models of its manoeuvre: {verdicts}); the strongest own evidence: {ev or 'none'}")
    found, alone = {}, {}
    for cut in CUTS:
        rows = [r for r in records if r.log == cut and all(manoeuvre(n) == manoeuvre(cut) for n in r.subset)]
        size = int(cut.split("_")[1].rstrip("m"))
        if rows and all(r.status == "fault" for r in rows):
            found[manoeuvre(cut)] = min(size, found.get(manoeuvre(cut), size))
        if rows and all(r.status == "fault" and len(r.motors) == 1 for r in rows):
            alone[manoeuvre(cut)] = min(size, alone.get(manoeuvre(cut), size))
    sizes = lambda d: ", ".join(f"{m} {v} mm" for m, v in sorted(d.items())) or "none"  # noqa: E731
    out.append(f"Smallest cut `fault` by every model of its manoeuvre: {sizes(found)}; with one motor named: "
               f"{sizes(alone)} (the shared data hold cuts of 10 and 25 mm in hover, 25 mm in straight flight). "
               "Below that the verdict states the likeliest motor, how far its evidence is from the limit (its z "
               "against the z the budget needs) and the chance a healthy flight's level reaches its level (Student t); "
               "the 10 mm cut's motor is not documented (motor 4 is the likeliest by both quadfdd's and the trim "
               "rule's evidence).")
    return "\n".join(out)


def counts(records: list[Scored], subset) -> dict:
    """What a pilot reads from one subset's model: cuts found, cuts named alone (their documented motor),
    wrong motors, and healthy flights (not trained on) flagged, of the same and the other manoeuvre."""
    rows = [r for r in records if r.subset == subset]
    own = {manoeuvre(n) for n in subset}
    out = {"cuts": 0, "found": 0, "alone": 0, "named_cuts": 0, "wrong": 0, "healthy_same": 0, "flag_same": 0,
           "healthy_other": 0, "flag_other": 0}
    for r in rows:
        if r.log in CUT_MOTOR:
            out["cuts"] += 1
            out["found"] += r.status == "fault"
            want = CUT_MOTOR[r.log]
            if want is not None:
                out["named_cuts"] += 1
                out["alone"] += r.status == "fault" and r.motors == want
                out["wrong"] += r.status == "fault" and bool(set(r.motors) - set(want))
        elif not r.trained_on:
            key = "same" if manoeuvre(r.log) in own else "other"
            out[f"healthy_{key}"] += 1
            out[f"flag_{key}"] += r.status == "fault"
    return out


def cell(r: Scored) -> str:
    named = f" {','.join(map(str, r.motors)) or '-'}" if r.status == "fault" else ""
    return f"{r.status}{named}" + (" (trained on)" if r.trained_on else "")


def label(subset) -> str:
    return " + ".join(Path(n).stem.replace("_good_prop", "") for n in subset)


def table(records, limits, names) -> str:
    lines = ["| trained on | fast / slow limits (x 99 %); motors 1-4 own limits (% of thrust) | "
             + " | ".join(Path(n).stem for n in names)
             + " | cuts found | cut motor named alone | wrong motors | healthy flagged (same / other manoeuvre) |",
             "|---" * (len(names) + 6) + "|"]
    for subset, (lim, _) in limits.items():
        by = {r.log: r for r in records if r.subset == subset}
        c = counts(records, subset)
        lim_s = " / ".join("-" if lim[k] is None else f"{lim[k]:.1f}" for k in ("fast", "slow"))
        lim_s += "; " + (" / ".join(f"{100 * v:.1f}" for v in lim["motors"]) or "-")
        lines.append(f"| {label(subset)} | {lim_s} | " + " | ".join(cell(by[n]) for n in names)
                     + f" | {c['found']}/{c['cuts']} | {c['alone']}/{c['named_cuts']} | {c['wrong']} | "
                       f"{c['flag_same']}/{c['healthy_same']} / {c['flag_other']}/{c['healthy_other']} |")
    return "\n".join(lines)


def totals(records, limits) -> dict:
    out: dict = {}
    for subset in limits:
        for k, v in counts(records, subset).items():
            out[k] = out.get(k, 0) + v
    return out


def totals_line(records, limits) -> str:
    t = totals(records, limits)
    return (f"Over {len(limits)} training subsets: cuts found {t['found']} of {t['cuts']}; a cut's documented motor "
            f"named alone {t['alone']} of {t['named_cuts']}; a wrong motor named {t['wrong']} times; healthy flights "
            f"not trained on flagged `fault` {t['flag_same']} of {t['healthy_same']} (same manoeuvre) and "
            f"{t['flag_other']} of {t['healthy_other']} (the other).")


def monotone_violations(records: list[Scored], limits, held: bool | None = None) -> list[str]:
    """Every training subset S and S + one healthy flight where the bigger set turned a cut found by S
    into a miss, or a healthy flight (in neither) that S left `no fault` into `fault`; `held` True: only
    where the added flight is of a manoeuvre S already holds, False: only of the other, None: both."""
    by = {(r.subset, r.log): r for r in records}
    out = []
    subsets = list(limits)
    for small in subsets:
        for big in subsets:
            if len(big) != len(small) + 1 or not set(small) < set(big):
                continue
            added = next(n for n in big if n not in small)
            if held is not None and (manoeuvre(added) in {manoeuvre(n) for n in small}) != held:
                continue
            for name in {r.log for r in records}:
                a, b = by[(small, name)], by[(big, name)]
                if name in CUT_MOTOR and a.status == "fault" and b.status != "fault":
                    out.append(f"{label(small)} -> {label(big)}: {name} {a.status} -> {b.status}")
                elif name not in CUT_MOTOR and not b.trained_on and a.status == "no fault" and b.status == "fault":
                    out.append(f"{label(small)} -> {label(big)}: {name} no fault -> fault")
    return out


#: horizontal speed (m/s) below which a sample counts as stationary (`condition_table`)
STATIONARY_MS = 0.3


def ground_speed(name: str, log):
    """(t, horizontal speed in m/s) of a shared ArduPilot log from its EKF's velocity (XKF1 VN, VE; the
    scorer does not read it), on the log's time base."""
    import numpy as np
    from pymavlink import DFReader

    reader = DFReader.DFReader_binary(str(fd.CUT / name), zero_time_base=False)
    rows = []
    while (m := reader.recv_match(type=["XKF1"])) is not None:
        if getattr(m, "C", 0) == 0:
            rows.append((m.TimeUS, float(np.hypot(m.VN, m.VE))))
    a = np.array(rows, dtype=float)
    return (a[:, 0] - log.meta["format_info"]["time_origin_us"]) * 1e-6, a[:, 1]


def condition_table(logs: dict, train=GOOD["straight"]) -> str:
    """Whether the other manoeuvre is another flight condition: per ArduPilot log, the share of its scored
    samples at which the vehicle moved (horizontal speed over `STATIONARY_MS`), and each motor's mean own
    loss (`motor_evidence.own_evidence`) over its stationary samples under a model of `train`."""
    import numpy as np

    from quadfdd.fdd.motor_evidence import motor_groups, own_evidence
    from quadfdd.flight.model import FlightFDD

    model = FlightFDD().fit([logs[n] for n in train])
    groups = motor_groups(model.fdd_.variables_["motor"])
    lines = [f"| log | scored samples moving (> {STATIONARY_MS:g} m/s) | each motor's mean own loss when stationary, "
             f"model of {label(train)} (% of thrust: motor 1 / 2 / 3 / 4) |", "|---|---|---|"]
    for name, log in logs.items():
        scorer = model.scorer()
        scorer.update({c: log.frame[c].to_numpy() for c in log.frame.columns})
        scorer.close()
        t, x = np.array(scorer.series["t"]), np.array(scorer.series["motor_x"])
        ts, v = ground_speed(name, log)
        still = np.interp(t, ts, v) <= STATIONARY_MS
        own = own_evidence(x[still], groups)
        lines.append(f"| {Path(name).stem}{' (trained on)' if name in train else ''} | {100 * (1 - still.mean()):.0f} % | "
                     + " / ".join(f"{100 * own[c].mean():.1f}" for c in sorted(own)) + " |")
    return "\n".join(lines)


def level_table(logs: dict, models=(GOOD["straight"][:1], GOOD["straight"])) -> str:
    """Why a model of the other manoeuvre's session flags a hover flight on a 5 s stretch and not on its
    level: per model and hover log, the strongest motor's 5 s mean peak over its own limit, its level from
    its first passing to the end over that level's limit (`motor_evidence.persistent`), the verdict, and the
    one-sided trim rule's z for that motor (its share in the middle of the flight) against its k."""
    from flight_baselines import ONE_SIDED_K, commands, segment_rows
    from quadfdd.fdd.motor_evidence import persistent
    from quadfdd.flight.baseline_rules import TrimRule
    from quadfdd.flight.model import FlightFDD

    lines = ["| trained on | log | strongest motor | its 5 s mean's peak (x its limit) | its level from then on "
             "(x the level's limit, over s) | verdict | trim rule z (k) |", "|---|---|---|---|---|---|---|"]
    for train in models:
        model = FlightFDD().fit([logs[n] for n in train])
        rule = TrimRule(k=ONE_SIDED_K, sided="higher").fit(
            [(f["t"].to_numpy(), commands(f)) for f in (segment_rows(logs[n]) for n in train)])
        for name in [n for n in logs if manoeuvre(n) == "hover"]:
            log = logs[name]
            scorer = model.scorer()
            scorer.update({c: log.frame[c].to_numpy() for c in log.frame.columns})
            scorer.close()
            peaks = scorer.rules.motor_peaks
            c = max(peaks, key=lambda m: peaks[m][0])
            held = persistent(scorer.rules.motor_levels, model.fdd_.calibration_.get("motors"),
                              (scorer.first_t, scorer.last_t)).get(c)
            rows = segment_rows(log)
            z = rule.diagnose(rows["t"].to_numpy(), commands(rows)).z[c - 1]
            v = scorer.verdict
            lines.append(f"| {label(train)} | {Path(name).stem} | {c} | {peaks[c][0]:.2f} | "
                         + (f"{held[0] / held[2]:.2f} ({100 * held[0]:.1f} % against {100 * held[2]:.1f} %, "
                            f"{held[1]:.0f} s)" if held else "-")
                         + f" | {v.status}{' ' + ','.join(map(str, v.components)) if v.components else ''} | "
                           f"{z:.1f} ({rule.k_:g}) |")
    return "\n".join(lines)


def load_logs(cache=None) -> dict:
    cache = cache or fd.LogCache()
    names = [*GOOD["hover"], *CUTS[:2], *GOOD["straight"], CUTS[2]]
    return {n: cache.read(fd.CUT / n) for n in names if (fd.CUT / n).is_file()}


def edited_report(logs: dict) -> str:
    """Each edited flight joining the training subsets of its manoeuvre: the verdicts with and without it."""
    out = []
    for base, how in (("straight_good_prop_1.BIN", "heading"), ("hover_good_prop_1.BIN", "trim")):
        if base not in logs:
            continue
        odd = edited(logs[base], how)
        name = odd.meta["source"]
        pool = {**logs, name: odd}
        m = manoeuvre(base)
        subsets = [(m, s) for s in (GOOD[m], )] + [(m, (*GOOD[m], name))]
        records, limits = score_subsets(pool, subsets)
        out.append(f"**{name}** ({how} edit of {base}) joining the {m} flights:\n")
        out.append(table(records, limits, list(pool)))
        for subset, (_, notes) in limits.items():
            odd_notes = [n for n in notes if "unusual" in n]
            if odd_notes:
                out.append(f"\n{label(subset)}: " + " ".join(odd_notes))
        out.append("")
    return "\n".join(out)


#: the settings whose sensitivity `--sensitivity` publishes: module, constant, values (the default first)
SENSITIVITY = (("quadfdd.fdd.motor_evidence", "LEVEL_PRIOR_DF", (8.0, None, 2.0, 4.0, 6.0, 12.0, 16.0, 32.0)),
               ("quadfdd.fdd.motor_evidence", "LEVEL_MIN_WINDOWS", (2, 1, 4)),
               ("quadfdd.fdd.motor_evidence", "SPREAD_BOUND", (None, 0.25, 0.1)),
               ("quadfdd.fdd.motor_evidence", "MOTOR_WINDOW_S", (None, 20.0)),
               ("quadfdd.fdd.budget.between_flights", "UNUSUAL_Z", (3.09, 2.0, 5.0)))
#: the cross-validated loss of a setting over every training subset, each model scoring the flights it was not
#: trained on: a documented cut whose motor is not named alone, a wrong motor, a healthy flight `fault`
LOSS = {"missed": 1.0, "wrong": 1.0, "flagged": 1.0}


def cv_loss(t: dict) -> float:
    """`LOSS` of the totals `t` (`totals`)."""
    return (LOSS["missed"] * (t["named_cuts"] - t["alone"]) + LOSS["wrong"] * t["wrong"]
            + LOSS["flagged"] * (t["flag_same"] + t["flag_other"]))


def ten_mm_named(records: list[Scored]) -> int:
    """How many models call the 10 mm cut `fault` naming motor 4 alone (its likeliest motor; not documented)."""
    return sum(r.log == CUTS[0] and r.status == "fault" and r.motors == (4,) for r in records)


def sensitivity(logs: dict) -> str:
    """Each setting of `SENSITIVITY` moved over its values, the others at their defaults: the totals over
    every training subset, the monotonicity count, and whether the edited flights are still caught."""
    import importlib

    lines = ["| setting | value | cuts' motor named alone | wrong motors | healthy flagged (same / other) | "
             "cross-validated loss | monotone breaks (same / other manoeuvre added) | edited flights left out | "
             "10 mm cut: motor 4 named alone |", "|---|---|---|---|---|---|---|---|---|"]
    best: dict = {}
    tens = []  # (10 mm cut named, healthy flagged, setting)
    subsets = training_subsets(list(logs))
    default = None
    for module, name, values in SENSITIVITY:
        mod = importlib.import_module(module)
        old = getattr(mod, name)
        try:
            for v in values:
                setattr(mod, name, v)
                if v == old and default is not None:  # every setting at its default: one run serves all
                    records, limits = default
                else:
                    records, limits = score_subsets(logs, subsets)
                    if v == old:
                        default = (records, limits)
                t = totals(records, limits)
                caught = 0
                for base, how in (("straight_good_prop_1.BIN", "heading"), ("hover_good_prop_1.BIN", "trim")):
                    from quadfdd.flight.model import FlightFDD

                    odd = edited(logs[base], how)
                    m = FlightFDD().fit([*(logs[g] for g in GOOD[manoeuvre(base)]), odd])
                    caught += m.left_out_ == [odd.meta["source"]]
                loss = cv_loss(t)
                best.setdefault(name, []).append((loss, v, v == old))
                tens.append((ten_mm_named(records), t["flag_same"] + t["flag_other"], f"{name} {v}"))
                lines.append(f"| {name} | {v}{' (default)' if v == old else ''} | {t['alone']}/{t['named_cuts']} | "
                             f"{t['wrong']} | {t['flag_same']}/{t['healthy_same']} / {t['flag_other']}/{t['healthy_other']} "
                             f"| {loss:g} | {len(monotone_violations(records, limits, True))} / "
                             f"{len(monotone_violations(records, limits, False))} | {caught}/2 | "
                             f"{ten_mm_named(records)}/{len(limits)} |")
        finally:
            setattr(mod, name, old)
    notes = []
    for name, rows in best.items():
        low = min(loss for loss, _, _ in rows)
        tied = [str(v) for loss, v, _ in rows if loss == low]
        default = next(v for _, v, d in rows if d)
        notes.append(f"{name}: least loss {low:g} at {', '.join(tied)} (default {default}"
                     + (", among them" if str(default) in tied else ", not among them: to change") + ")")
    return "\n".join(lines) + "\n\nCross-validated loss (a documented cut's motor not named alone, a wrong motor, a " \
        "healthy flight `fault`, each 1, over every training subset's model scoring the flights it was not trained " \
        "on): " + "; ".join(notes) + ". " + ten_mm_sentence(tens, len(subsets))


def ten_mm_sentence(tens, n_subsets: int) -> str:
    """Whether any setting names the 10 mm cut's motor 4 in more subsets than the defaults without a flag."""
    default = tens[0][0]
    clean = max((n for n, flags, _ in tens if flags == 0), default=0)
    more = [f"{what} ({n}/{n_subsets}, {flags} healthy flagged)" for n, flags, what in tens if n > default]
    return (f"The 10 mm cut's motor 4 (its likeliest; not documented) is named alone in {default} of {n_subsets} "
            f"subsets at the defaults and in at most {clean} by a setting that flags no healthy flight"
            + (f"; more only by {', '.join(more)}." if more else "."))



def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--readme", type=Path)
    ap.add_argument("--edited", action="store_true", help="also the subsets an edited (unusual) flight joins")
    ap.add_argument("--sensitivity", action="store_true",
                    help="only the sensitivity of the verdicts to the settings of SENSITIVITY (README: flight_sensitivity)")
    args = ap.parse_args(argv)
    logs = load_logs()
    if args.sensitivity:
        text = sensitivity(logs)
        if args.readme:
            from readme_tables import replace_sections

            replace_sections(args.readme, {"flight_sensitivity": text})
        print(text)
        return
    names = list(logs)
    records, limits = score_subsets(logs, training_subsets(names))
    text = table(records, limits, names) + "\n\n" + totals_line(records, limits)
    same, other = monotone_violations(records, limits, True), monotone_violations(records, limits, False)
    text += (f" Adding one healthy flight of a manoeuvre the training subset already holds turned a found cut into a "
             f"miss, or a healthy flight into `fault`, {len(same)} time(s)" + (": " + "; ".join(same) if same else "")
             + f"; adding a flight of the manoeuvre it did not hold, {len(other)} time(s)"
             + (": " + "; ".join(other) if other else "") + ".")
    text += "\n\n" + smaller_cuts(records)
    text += "\n\nWhere the other manoeuvre's flights differ (`condition_table`):\n\n" + condition_table(logs)
    text += ("\n\nA stretch or a level (`level_table`): the hover flights under models of the straight-line "
             "session:\n\n" + level_table(logs))
    if args.edited:
        text += "\n\n" + edited_report(logs)
    if args.readme:
        from readme_tables import replace_sections

        replace_sections(args.readme, {"flight_subsets": text})
    print(text)


if __name__ == "__main__":
    main()
