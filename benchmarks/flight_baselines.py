"""This tool's verdict on every shared log beside the rules a user already has.

Run from the repository root (needs ../shared/data)::

    PYTHONPATH=src python benchmarks/flight_baselines.py
    PYTHONPATH=src python benchmarks/flight_baselines.py --readme README.md

It also writes ``tables:trim_margin`` (`flight_trim_margin.report`): how far the 10 mm cut stands out of the
healthy flights by each rule, and the false-flag rate the trim rule's k stands for; and ``tables:level_spread``
(`flight_level_spread.report`): what sets the spread of quadfdd's level test, and its alternatives measured.

Per log: the flight scorer (`FlightFDD`, trained as `benchmarks/flight_data.py` says), (a) the trim rule,
(b) ArduPilot's thrust-loss check and (c) PX4's ESC-current motor-failure check, all three from
`quadfdd.flight.baseline_rules` (its docstring cites the firmware source each implements). The
trim rule is fitted on the same healthy flights as the scorer; on a labelled log it reads the middle of
the flight before the onset (it must stay quiet) and the flight after the onset (it must name the
motor). The firmware checks read what they need beyond the scored columns from the log itself:
ArduPilot CTUN.ThI (throttle in) and CTUN.CRt (climb rate); PX4 vehicle_attitude_setpoint thrust and
vehicle_local_position vz, and esc_status currents with actuator_motors. They run over the armed,
airborne rows, as the firmware does. The sentences under the table are generated from its numbers.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import flight_data as fd  # noqa: E402

#: ArduPilot outputs are normalised over the PWM range; MOT_SPIN_MAX (0.95 in every shared log) is full thrust
ARDUPILOT_FULL_OUTPUT = 0.95


def _interp(t, ts, values):
    ts, values = np.asarray(ts, dtype=float), np.asarray(values, dtype=float)
    ok = np.isfinite(ts) & np.isfinite(values)
    if ok.sum() < 2:
        return None
    return np.interp(t, ts[ok], values[ok])


def flight_condition(path: Path, log) -> dict:
    """Throttle in (0..1), climb rate (up positive) and, where logged, ESC currents and thrust commands,
    on the log's time base; a key is absent when the log does not hold it."""
    t = log.frame["t"].to_numpy(dtype=float)
    out = {}
    if log.meta["format"] == "dataflash":
        from pymavlink import DFReader

        origin = log.meta["format_info"]["time_origin_us"]
        reader = DFReader.DFReader_binary(str(path), zero_time_base=False)
        rows = []
        while (m := reader.recv_match(type=["CTUN"])) is not None:
            rows.append((m.TimeUS, m.ThI, m.CRt))
        if rows:
            a = np.array(rows, dtype=float)
            ts = (a[:, 0] - origin) * 1e-6
            for key, col in (("throttle_in", 1), ("climb_rate", 2)):
                v = _interp(t, ts, a[:, col])
                if v is not None:
                    out[key] = v
        return out
    if log.meta["format"] == "ulog":
        from pyulog import ULog

        start = log.meta["format_info"]["start_timestamp_us"]
        u = ULog(str(path), ["vehicle_attitude_setpoint", "vehicle_local_position", "esc_status", "actuator_motors"])
        topics = {d.name: d.data for d in u.data_list if d.multi_id == 0}

        def time_of(d):
            return (d["timestamp"].astype(float) - start) * 1e-6

        if "vehicle_attitude_setpoint" in topics:
            d = topics["vehicle_attitude_setpoint"]
            v = _interp(t, time_of(d), -d["thrust_body[2]"])
            if v is not None:
                out["throttle_in"] = v
        if "vehicle_local_position" in topics:
            d = topics["vehicle_local_position"]
            v = _interp(t, time_of(d), -d["vz"])
            if v is not None:
                out["climb_rate"] = v
        n = log.n_motors
        if "esc_status" in topics and "actuator_motors" in topics:
            e, m = topics["esc_status"], topics["actuator_motors"]
            cur = [_interp(t, time_of(e), e.get(f"esc[{i}].esc_current", np.full(e["timestamp"].size, np.nan)))
                   for i in range(n)]
            thr = [_interp(t, time_of(m), m.get(f"control[{i}]", np.full(m["timestamp"].size, np.nan)))
                   for i in range(n)]
            if all(c is not None for c in cur + thr) and np.nanmax(np.column_stack(cur)) > 0:
                out["esc_current"], out["thrust"] = np.column_stack(cur), np.column_stack(thr)
    return out


def commands(frame):
    """Normalised motor commands (V / battery) of a log frame."""
    volts = [c for c in frame.columns if c.startswith("V") and c[1:].isdigit()]
    return frame[volts].to_numpy(dtype=float) / np.maximum(frame["battery_v"].to_numpy(dtype=float)[:, None], 1e-9)


def segment_rows(log):
    from quadfdd.logs.timeline.segments import select_segment

    segs = select_segment(log.frame)
    return segs.select(log.frame, segs.best)


def airborne(frame):
    keep = np.ones(len(frame), dtype=bool)
    for col, want in (("armed", True), ("landed", False)):
        if col in frame:
            keep &= frame[col].to_numpy(dtype=bool) == want
    return frame[keep]


def trim_cell(case, result: dict) -> str:
    from quadfdd.flight.baseline_rules import TrimRule

    if not case.train:
        result["trim"] = None
        return "needs other healthy flights of the vehicle: none"
    rule = TrimRule()
    try:
        rule.fit([(f["t"].to_numpy(), commands(f)) for f in map(segment_rows, case.train)])
        rows = segment_rows(case.log)
    except Exception as exc:  # noqa: BLE001 - the rule's failure is listed, not raised
        result["trim"] = None
        return f"not applied: {str(exc).splitlines()[0]}"
    t = rows["t"].to_numpy()
    if case.onset_s is None:
        r = rule.diagnose(t, commands(rows))
        result["trim"] = {"pre": None, "post": r}
        return (f"motor {','.join(map(str, r.motors))} (z {max(abs(r.z)):.1f} > k {r.k:.1f})" if r.flagged
                else f"no flag (largest z {max(abs(r.z)):.1f}, k {r.k:.1f})")
    pre, post = t < case.onset_s - fd.PRE_ONSET_MARGIN_S, t >= case.onset_s
    rp = rule.diagnose(t[pre], commands(rows)[pre])
    rq = rule.diagnose(t[post], commands(rows)[post], middle=1.0)
    result["trim"] = {"pre": rp, "post": rq}
    fmt = lambda r: f"motor {','.join(map(str, r.motors))}" if r.flagged else "no flag"  # noqa: E731
    return f"before onset {fmt(rp)}; after {fmt(rq)} (k {rq.k:.1f})"


def ardupilot_cell(case, cond, result: dict) -> str:
    from quadfdd.flight.baseline_rules import thrust_loss_check

    if "throttle_in" not in cond or "climb_rate" not in cond:
        result["ardupilot"] = None
        return "needs throttle and climb rate: not in this log"
    frame = case.log.frame
    keep = frame.index.isin(airborne(frame).index)
    f = frame[keep]
    deg = np.rad2deg
    err = deg(np.hypot(f["phi"] - f["phi_ref"], f["theta"] - f["theta_ref"]).to_numpy(dtype=float))
    sat = ARDUPILOT_FULL_OUTPUT if case.log.meta["format"] == "dataflash" else 0.98
    r = thrust_loss_check(f["t"].to_numpy(), commands(f), cond["throttle_in"][keep], deg(f["phi_ref"].to_numpy()),
                          deg(f["theta_ref"].to_numpy()), cond["climb_rate"][keep], err, saturation=sat)
    result["ardupilot"] = r
    if r.triggered:
        return f"Potential Thrust Loss ({r.motor}) at {r.first_s:.1f} s" + (f", {r.n_triggers} times" if r.n_triggers > 1 else "")
    c = r.conditions
    return (f"silent (throttle >= 0.9 or a motor at max {c['throttle at least 0.9 or a motor at its maximum']:.0%} "
            f"of the flight, descending {c['descending']:.0%}, all at once {c['all at once']:.0%})")


def px4_cell(case, cond, result: dict) -> str:
    from quadfdd.flight.baseline_rules import motor_current_check

    if "esc_current" not in cond:
        result["px4"] = None
        return "needs ESC current: not in this log"
    t = case.log.frame["t"].to_numpy()
    keep = case.log.frame.index.isin(airborne(case.log.frame).index)
    flagged = motor_current_check(t[keep], cond["thrust"][keep], cond["esc_current"][keep])
    result["px4"] = flagged
    ratio = np.nanmin(cond["esc_current"][keep] / np.maximum(np.abs(cond["thrust"][keep]), 0.2))
    return (", ".join(f"motor {m} at {s:.1f} s" for m, s in flagged.items()) if flagged
            else f"silent (lowest current per thrust {ratio:.1f} A, flagged below 2.0)")


def truth(case) -> str:
    if case.healthy:
        return "healthy"
    if case.onset_s is not None:
        return f"motor 1 loss of effectiveness from {case.onset_s:.1f} s"
    if case.motors:
        return "25 mm cut propeller (motor 1)"
    return "10 mm cut propeller (motor not documented)"


def rows_for(cache) -> list[dict]:
    out = []
    for case in fd.all_cases(cache):
        res = {"case": case}
        try:
            _, s = case.diagnose()
            res["tool"] = s
            motors = fd.motors(s)
            res["tool_cell"] = f"{s.status}" + (f" (motor {motors})" if s.status == "fault" else "")
        except Exception as exc:  # noqa: BLE001
            res["tool"], res["tool_cell"] = None, f"not scored: {str(exc).splitlines()[0]}"
        res["trim_cell"] = trim_cell(case, res)
        path = Path(case.log.meta.get("path", "")) if case.log.meta.get("path") else _path_of(case)
        cond = flight_condition(path, case.log)
        res["ardupilot_cell"] = ardupilot_cell(case, cond, res)
        res["px4_cell"] = px4_cell(case, cond, res)
        out.append(res)
    return out


def _path_of(case) -> Path:
    name = case.log.meta["source"]
    for folder in (fd.CUT, fd.RFLY, fd.PX4_SAMPLE.parent):
        if (folder / name).is_file():
            return folder / name
    raise FileNotFoundError(name)


# ---------------------------------------------------------------------------------- judging
def _right(res, rule) -> tuple[bool | None, bool | None]:
    """(right verdict, motor 1 named alone) of `rule` on one log; None where the rule cannot answer."""
    case = res["case"]
    m1 = case.motors == fd.MOTOR_1 and not case.healthy
    if rule == "tool":
        s = res["tool"]
        if s is None:
            return None, None
        what = fd.outcome(case, s)
        if case.healthy:  # inconclusive is no false alarm
            return what != "false fault", None
        return what == "found", (what == "found" and list(s.components) == [1]) if m1 else None
    if rule == "trim":
        tr = res["trim"]
        if tr is None:
            return None, None
        if case.healthy:
            return not tr["post"].flagged, None
        ok = tr["post"].flagged and (tr["pre"] is None or not tr["pre"].flagged)
        return ok, (tr["post"].motors == [1]) if m1 else None
    if rule == "ardupilot":
        r = res["ardupilot"]
        if r is None:
            return None, None
        if case.healthy:
            return not r.triggered, None
        ok = r.triggered and (case.onset_s is None or r.first_s >= case.onset_s - fd.EARLY_ALARM_S)
        return ok, (ok and r.motor == 1) if m1 else None
    r = res["px4"]
    if r is None:
        return None, None
    if case.healthy:
        return not r, None
    ok = bool(r) and (case.onset_s is None or min(r.values()) >= case.onset_s - fd.EARLY_ALARM_S)
    return ok, (ok and list(r) == [1]) if m1 else None


RULES = {"tool": "this tool", "trim": "the trim rule", "ardupilot": "ArduPilot's thrust-loss check",
         "px4": "PX4's ESC-current check"}


def summary(rows) -> str:
    lines = ["| rule | healthy flights without a false alarm (`fault`, a flag, a trigger) | faults found | motor 1 named alone (documented motor-1 faults) |",
             "|---|---|---|---|"]
    judged = {rule: [(_right(r, rule), r) for r in rows] for rule in RULES}
    for rule, name in RULES.items():
        h = [ok for (ok, _), r in judged[rule] if r["case"].healthy and ok is not None]
        f = [ok for (ok, _), r in judged[rule] if not r["case"].healthy and ok is not None]
        m = [alone for (_, alone), r in judged[rule] if alone is not None]
        lines.append(f"| {name} | {sum(h)} of {len(h)} | {sum(f)} of {len(f)} | {sum(m)} of {len(m)} |")
    lines.append("")
    for rule in ("trim", "ardupilot", "px4"):
        answered = [(ok, r) for (ok, _), r in judged[rule] if ok is not None]
        if not answered:
            lines.append(f"- **{RULES[rule].capitalize()}** answers on none of the shared logs.")
            continue
        tool = {id(r): ok for (ok, _), r in judged["tool"]}
        wins = [r["case"].name for ok, r in answered if ok and tool.get(id(r)) is False]
        losses = [r["case"].name for ok, r in answered if not ok and tool.get(id(r))]
        both_wrong = [r["case"].name for ok, r in answered if not ok and tool.get(id(r)) is False]
        text = f"- **{RULES[rule][0].upper() + RULES[rule][1:]}** answers on {len(answered)} of {len(rows)} logs (right on {sum(ok for ok, _ in answered)})"
        text += (f"; it is right where this tool is not on {', '.join(wins)}" if wins
                 else "; it is right on no log where this tool is wrong")
        text += (f"; this tool is right where it is not on {', '.join(losses)}" if losses
                 else "; it is wrong on no log where this tool is right")
        if both_wrong:
            text += f"; both wrong on {', '.join(both_wrong)}"
        alone = [a for (_, a), _r in judged[rule] if a is not None]
        tool_alone = [a for (_, a), _r in judged["tool"] if a is not None]
        if alone:
            text += (f"; it names motor 1 alone on {sum(alone)} of {len(alone)} documented motor-1 faults "
                     f"(this tool {sum(tool_alone)} of {len(tool_alone)})")
        lines.append(text + ".")
    return "\n".join(lines)


def table(rows) -> str:
    lines = ["| log | what it holds | this tool | (a) trim rule | (b) ArduPilot thrust-loss check | "
             "(c) PX4 ESC-current check |", "|---|---|---|---|---|---|"]
    for r in rows:
        c = r["case"]
        lines.append(f"| {c.name} | {truth(c)} | {r['tool_cell']} | {r['trim_cell']} | {r['ardupilot_cell']} | "
                     f"{r['px4_cell']} |")
    return "\n".join(lines) + "\n\n" + summary(rows)


# ------------------------------------------------------------------ every training subset, side by side
#: the one-sided practitioner's trim rule: a motor commanded more than 3 healthy standard deviations over its share
ONE_SIDED_K = 3.0


def trim_subset_counts(logs: dict, subset) -> tuple[dict, dict]:
    """The one-sided trim rule fitted on `subset`'s healthy flights, on every ArduPilot log: the counts of
    `flight_subsets.counts` and each log's flagged motors."""
    import flight_subsets as fs
    from quadfdd.flight.baseline_rules import TrimRule

    rule = TrimRule(k=ONE_SIDED_K, sided="higher")
    rule.fit([(f["t"].to_numpy(), commands(f)) for f in (segment_rows(logs[n]) for n in subset)])
    records = []
    for name, log in logs.items():
        rows = segment_rows(log)
        r = rule.diagnose(rows["t"].to_numpy(), commands(rows))
        records.append(fs.Scored(subset, "", name, name in subset, "fault" if r.flagged else "no fault",
                                 tuple(r.motors), None, strongest=(int(np.argmax(r.z)) + 1, float(np.max(r.z)))))
    return fs.counts(records, subset), {r.log: r for r in records}


COLUMNS = (("alone", "cut motor named alone"), ("wrong", "wrong motors"), ("flag_same", "healthy flagged, same manoeuvre"),
           ("flag_other", "healthy flagged, other manoeuvre"), ("ten", "10 mm cut: motor 4 named alone"))
#: the 10 mm cut and the motor both rules' evidence points at (its motor is not documented)
TEN_MM, TEN_MM_MOTOR = "hover_10mm_cut_1.BIN", (4,)
#: the RflyMAD logs' columns (`rflymad_side_by_side`)
RFLY_COLUMNS = (("rfly_alone", "RflyMAD motor-1 faults named alone"), ("rfly_wrong", "RflyMAD wrong motors"),
                ("rfly_before", "RflyMAD flagged before the onset"))
#: which way a column is better
HIGHER_IS_BETTER = {"alone": True, "wrong": False, "flag_same": False, "flag_other": False, "ten": True,
                    "rfly_alone": True,
                    "rfly_wrong": False, "rfly_before": False}


def subsets_table(cache) -> str:
    """quadfdd and the one-sided trim rule, fitted on every training subset of the shared healthy flights
    (`flight_subsets.training_subsets`), on every ArduPilot log: per subset and in total."""
    import flight_subsets as fs

    logs = fs.load_logs(cache)
    subsets = fs.training_subsets(list(logs))
    records, limits = fs.score_subsets(logs, subsets)
    head = " | ".join(f"{label}: quadfdd / trim rule" for _, label in COLUMNS)
    lines = [f"| trained on | {head} |", "|---" * (len(COLUMNS) + 1) + "|"]
    total = {"quadfdd": {}, "trim": {}}
    margins = []
    for _, subset in subsets:
        (theirs, by_log), ours = trim_subset_counts(logs, subset), fs.counts(records, subset)
        # the 10 mm cut's motor is not documented: motor 4, the likeliest by both rules' evidence, named alone
        mine = next((x for x in records if x.subset == subset and x.log == TEN_MM), None)
        ours = {**ours, "ten": int(mine is not None and mine.status == "fault" and mine.motors == TEN_MM_MOTOR),
                "tens": int(mine is not None)}
        rule = by_log.get(TEN_MM)
        theirs = {**theirs, "ten": int(rule is not None and rule.status == "fault" and rule.motors == TEN_MM_MOTOR),
                  "tens": int(rule is not None)}
        if theirs["ten"]:  # how far the rule's k sat from the healthy flights it did not flag, where it named it
            margins.append((rule.strongest[1], max(r.strongest[1] for n, r in by_log.items()
                                                   if n not in subset and n not in fs.CUT_MOTOR)))
        for who, c in (("quadfdd", ours), ("trim", theirs)):
            for k, v in c.items():
                total[who][k] = total[who].get(k, 0) + v
        cells = []
        for key, _ in COLUMNS:
            n = {"alone": "named_cuts", "wrong": "cuts", "flag_same": "healthy_same", "flag_other": "healthy_other",
                 "ten": "tens"}[key]
            cells.append(f"{ours[key]}/{ours[n]} / {theirs[key]}/{theirs[n]}")
        lines.append(f"| {fs.label(subset)} | " + " | ".join(cells) + " |")
    t, r = total["quadfdd"], total["trim"]
    lines.append("| **all subsets** | " + " | ".join(
        f"**{t[k]} / {r[k]}**" for k, _ in COLUMNS) + " |")
    rfly, rq, rt = rflymad_side_by_side(cache)
    # the RflyMAD logs' columns beside the ArduPilot ones: a documented motor-1 fault named alone, a wrong
    # motor, a flag before the onset (healthy flight of the same vehicle)
    t = {**t, "rfly_alone": rq["alone"], "rfly_wrong": rq["wrong"], "rfly_before": rq["before"]}
    r = {**r, "rfly_alone": rt["alone"], "rfly_wrong": rt["wrong"], "rfly_before": rt["before"]}
    columns = COLUMNS + RFLY_COLUMNS
    better = [label for k, label in columns if (t[k] > r[k]) == HIGHER_IS_BETTER[k] and t[k] != r[k]]
    worse = [label for k, label in columns if (t[k] < r[k]) == HIGHER_IS_BETTER[k] and t[k] != r[k]]
    if margins:
        lines += ["", f"Where the trim rule names the 10 mm cut's motor 4 ({len(margins)} subsets) its z is "
                  f"{min(z for z, _ in margins):.1f}-{max(z for z, _ in margins):.1f}, and the largest z of a healthy "
                  f"flight it did not train on {min(h for _, h in margins):.1f}-{max(h for _, h in margins):.1f}, "
                  f"against k {ONE_SIDED_K:g}: the cut stands out of those healthy flights by "
                  f"{min(z - h for z, h in margins):.1f}-{max(z - h for z, h in margins):.1f} healthy sd."]
    lines += ["", f"On the {rq['faults']} RflyMAD logs (motor 1 loses effectiveness at a labelled onset; each log "
              "by quadfdd and the rule fitted on the flight before the onset of the other logs of its kind): "
              + "; ".join(f"{label} quadfdd {t[k]} / trim rule {r[k]}" for k, label in RFLY_COLUMNS) + ".", "", rfly]
    lines += ["", f"Over {len(subsets)} ArduPilot training subsets and the RflyMAD logs ({t['named_cuts']} scorings of a documented motor-1 cut, "
              f"{t['healthy_same']} of a healthy flight of the trained manoeuvre not trained on, {t['healthy_other']} of the "
              f"other manoeuvre): quadfdd is better on " + (", ".join(better) or "no column")
              + "; worse on " + (", ".join(worse) or "no column") + ". The trim rule is "
              f"`TrimRule(k={ONE_SIDED_K:g}, sided=\"higher\")` (each motor's share of the commands in the middle "
              "of the flight, flagged only above the healthy flights' 5 s blocks' mean + 3 sd); quadfdd's verdict "
              "counts a motor named only when the verdict is `fault`."]
    return "\n".join(lines)


def rflymad_side_by_side(cache) -> tuple[str, dict, dict]:
    """quadfdd and the one-sided trim rule on every RflyMAD log (motor 1 loses effectiveness at a labelled
    onset), each fitted on the flight before the onset of the other logs of its kind (`flight_data`): the
    rule reads the flight after the onset, and before it (less `PRE_ONSET_MARGIN_S`) for a false flag.
    Returns (the table, quadfdd's counts, the rule's)."""
    from quadfdd.flight.baseline_rules import TrimRule

    lines = ["| log | quadfdd | trim rule after the onset | trim rule before it |", "|---|---|---|---|"]
    ours = {"faults": 0, "alone": 0, "wrong": 0, "before": 0}
    theirs = dict(ours)
    for case in fd.all_cases(cache):
        if case.onset_s is None or not case.motors or not case.train:
            continue
        _, score = case.diagnose()
        named = tuple(score.components) if score.status == "fault" else ()
        rule = TrimRule(k=ONE_SIDED_K, sided="higher").fit(
            [(f["t"].to_numpy(), commands(f)) for f in map(segment_rows, case.train)])
        rows = segment_rows(case.log)
        t, u = rows["t"].to_numpy(), commands(rows)
        pre, post = t < case.onset_s - fd.PRE_ONSET_MARGIN_S, t >= case.onset_s
        after, before = rule.diagnose(t[post], u[post], middle=1.0), rule.diagnose(t[pre], u[pre])
        for counts, motors, early in ((ours, named, bool(score.false_alarm_before_onset)),
                                      (theirs, tuple(after.motors), before.flagged)):
            counts["faults"] += 1
            counts["alone"] += motors == tuple(case.motors)
            counts["wrong"] += bool(set(motors) - set(case.motors))
            counts["before"] += early
        fmt = lambda r: (f"motor {','.join(map(str, r.motors))} (z {max(r.z):.1f})" if r.flagged  # noqa: E731
                         else f"no flag (largest z {max(r.z):.1f})")
        lines.append(f"| {case.name} | {score.status}{' ' + ','.join(map(str, named)) if named else ''} | "
                     f"{fmt(after)} | {fmt(before)} |")
    return "\n".join(lines), ours, theirs


def rflymad_delay_table(cache) -> str:
    """On the RflyMAD logs (each scored by a model of the other logs of its kind): when the statistics'
    own rules (fast, slow, motor) first alarmed after the onset, beside the loss-of-control rule."""
    lines = ["| log | onset (s) | statistics' first alarm (rule) | its delay (s) | loss of control (s) | its delay (s) |",
             "|---|---|---|---|---|---|"]
    for case in fd.all_cases(cache):
        if case.onset_s is None:
            continue
        _, score = case.diagnose()
        stats = [e for e in score.episodes if e.rule != "loss of control"
                 and e.start_s >= case.onset_s - fd.EARLY_ALARM_S]
        first = min(stats, key=lambda e: e.start_s) if stats else None
        loc = score.loss_of_control
        lines.append(f"| {case.name} | {case.onset_s:.3f} | "
                     + (f"{first.start_s:.3f} ({first.rule}) | {first.start_s - case.onset_s:+.3f}" if first else
                        "none | -")
                     + (f" | {loc.t:.3f} | {loc.t - case.onset_s:+.3f} |" if loc is not None else " | none | - |"))
    return "\n".join(lines)


def main(argv=None):
    from readme_tables import replace_sections

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--readme", type=Path, default=None)
    ap.add_argument("--docs", type=Path, default=None)
    args = ap.parse_args(argv)
    if not fd.DATA.is_dir():
        sys.exit("../shared/data is absent")
    t0 = time.perf_counter()
    cache = fd.LogCache()
    from flight_level_spread import report as level_spread
    from flight_subsets import load_logs
    from flight_trim_margin import report as trim_margin

    tables = {"flight_baselines": table(rows_for(cache)), "trim_subsets": subsets_table(cache),
              "trim_margin": trim_margin(load_logs(cache)), "level_spread": level_spread(load_logs(cache)),
              "rflymad_delay": rflymad_delay_table(cache)}
    for path in (args.readme, args.docs):
        if path is not None:
            replace_sections(path, tables)
    if args.readme is None and args.docs is None:
        for name, body in tables.items():
            print(f"<!-- tables:{name} -->\n{body}\n<!-- /tables:{name} -->")
    print(f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)


if __name__ == "__main__":
    main()
