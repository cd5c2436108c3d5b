"""How far the 10 mm cut stands out of the healthy flights, by quadfdd's level test and by the one-sided trim
rule, on every training subset of the shared healthy flights; and what false-flag rate the rule's k stands for.

Run from the repository root (needs ../shared/data; `benchmarks/flight_baselines.py --readme README.md`
writes its table, ``tables:trim_margin``)::

    PYTHONPATH=src python benchmarks/flight_trim_margin.py

Per subset (each model scoring every ArduPilot log): the 10 mm cut's strongest statistic and the largest of a
healthy flight the model was not trained on, each rule in its own units:

- **quadfdd**: a motor's level over the scored flight (the mean of its own loss, `motor_evidence`) in healthy
  level spreads over its healthy mean (`motor_evidence.level_spread`), the chance a healthy flight's level
  reaches the cut's (Student t, what the verdict states) and the quantile the budget needs to name it
  (`level_limit`, at the motor's share of the budget over the flight);
- **the rule** (`TrimRule(k=3, sided="higher")`): its z (each motor's share of the commands in the middle of
  the flight, in the healthy flights' 5 s blocks' sd over their mean) against its k.

Then the rule's false-flag rate estimated from the healthy flights it did not train on: had its sd been a
new flight's spread, their z would have a root mean square of 1; the rate at k is the normal tail at
k / (their root mean square), over four motors. The same for quadfdd's level, beside the share of the budget
its quantile is set at. Last, the rule over a grid of k: what each k names and flags over every subset.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import flight_subsets as fs  # noqa: E402
from flight_baselines import ONE_SIDED_K, TEN_MM, TEN_MM_MOTOR, commands, segment_rows  # noqa: E402

#: the rule's k moved over these values (`k_grid`)
K_GRID = (2.5, 3.0, 3.5, 4.0)


def scorings(logs: dict, subsets) -> list[dict]:
    """Every log scored by quadfdd and the rule fitted on each subset: per (subset, log) the verdict, each
    motor's level z, its tail probability, the level quantile and share, and the rule's z per motor."""
    from quadfdd.fdd.motor_evidence import flight_level
    from quadfdd.flight.baseline_rules import TrimRule
    from quadfdd.flight.model import FlightFDD

    out = []
    for _, subset in subsets:
        model = FlightFDD().fit([logs[n] for n in subset])
        motors = {int(c): r for c, r in ((model.fdd_.calibration_ or {}).get("motors") or {}).items()}
        rule = TrimRule(k=ONE_SIDED_K, sided="higher").fit(
            [(f["t"].to_numpy(), commands(f)) for f in (segment_rows(logs[n]) for n in subset)])
        for name, log in logs.items():
            scorer = model.scorer(keep_series=False)
            scorer.update({c: log.frame[c].to_numpy() for c in log.frame.columns})
            scorer.close()
            flight_s = float(scorer.last_t - scorer.first_t)
            level = {}
            for c, lev in scorer.rules.motor_flight_levels.items():
                r = motors[int(c)]
                f = flight_level(lev, r, flight_s)  # what the verdict's `likeliest` states
                level[int(c)] = {"z": f["level_spreads"], "p": f["healthy_probability"], "q": f["t"],
                                 "share": float(r["share_per_minute"]) * flight_s / 60.0}
            rows = segment_rows(log)
            out.append({"subset": subset, "log": name, "trained_on": name in subset,
                        "status": scorer.verdict.status, "motors": tuple(scorer.verdict.components), "level": level,
                        "trim_z": np.asarray(rule.diagnose(rows["t"].to_numpy(), commands(rows)).z, dtype=float)})
    return out


def healthy_unseen(rows, subset=None) -> list[dict]:
    return [r for r in rows if r["log"] not in fs.CUT_MOTOR and not r["trained_on"]
            and (subset is None or r["subset"] == subset)]


def margin_table(rows, subsets) -> str:
    lines = ["| trained on | quadfdd: verdict on the 10 mm cut | its motor 4 level (level spreads), healthy "
             "reach it with p | naming needs (t) | largest healthy level (motor, log) | trim rule: 10 mm cut's "
             "motor 4 z | largest healthy z (motor, log) | k that names the cut and flags none |",
             "|---|---|---|---|---|---|---|---|"]
    for _, subset in subsets:
        cut = next(r for r in rows if r["subset"] == subset and r["log"] == TEN_MM)
        healthy = healthy_unseen(rows, subset)
        m = TEN_MM_MOTOR[0]
        lv = cut["level"][m]
        best_q = max(((h["level"][c]["z"], c, h["log"]) for h in healthy for c in h["level"]), default=None)
        best_t = max(((float(h["trim_z"][c - 1]), c, h["log"]) for h in healthy for c in range(1, 5)), default=None)
        tz = float(cut["trim_z"][m - 1])
        named = f"{cut['status']}" + (f" {','.join(map(str, cut['motors']))}" if cut["motors"] else "")
        window = (f"{max(best_t[0], 0):.1f}-{tz:.1f}" if best_t and tz > best_t[0] else "none") if best_t else f"below {tz:.1f}"
        fmt = lambda b: "-" if b is None else f"{b[0]:.1f} (motor {b[1]}, {Path(b[2]).stem})"  # noqa: E731
        lines.append(f"| {fs.label(subset)} | {named} | {lv['z']:.1f}, p {lv['p']:.2g} | {lv['q']:.1f} | {fmt(best_q)} | "
                     f"{tz:.1f} | {fmt(best_t)} | {window} |")
    return "\n".join(lines)


def false_flag_rate(z: np.ndarray, k: float) -> tuple[float, np.ndarray, float]:
    """(root mean square of the healthy z's `z` (flights x motors), the same per motor, the rate a flight flags
    at k: any of its motors over k, each motor's a normal tail at k / its own root mean square: the spread of
    a motor's trim from flight to flight is that motor's)."""
    from quadfdd.monitoring.limits import normal_tail

    per_motor = np.sqrt(np.mean(np.square(z), axis=0))
    quiet = np.prod([1.0 - float(normal_tail(k / s)) for s in per_motor])
    return float(np.sqrt(np.mean(np.square(z)))), per_motor, 1.0 - quiet


def calibrated_as_quadfdd(rows) -> tuple[int, int]:
    """(subsets whose 10 mm cut's motor 4 the rule names, healthy scorings it flags) with the rule's z
    calibrated as `motor_evidence.level_limit` calibrates a level."""
    import quadfdd.fdd.motor_evidence as me
    from quadfdd.monitoring.limits import t_quantile

    named, flagged = 0, 0
    prior = np.inf if me.LEVEL_PRIOR_DF is None else float(me.LEVEL_PRIOR_DF)
    for r in rows:
        n = len(r["subset"])
        share = float(np.mean([v["share"] for v in r["level"].values()]))
        q = float(t_quantile(1.0 - min(max(share, 1e-12), 0.5), prior + n - 1))
        z = r["trim_z"] / np.sqrt(1.0 + 1.0 / n)
        if r["log"] == TEN_MM:
            named += bool(z[TEN_MM_MOTOR[0] - 1] > q) and int(np.argmax(z)) + 1 == TEN_MM_MOTOR[0]
        elif r["log"] not in fs.CUT_MOTOR and not r["trained_on"]:
            flagged += bool((z > q).any())
    return named, flagged


def k_grid(logs: dict, subsets) -> tuple[str, dict]:
    """The rule at each k of `K_GRID` over every subset: the totals of `flight_baselines.COLUMNS`."""
    from flight_baselines import trim_subset_counts

    lines = ["| k | cut motor named alone | wrong motors | healthy flagged (same / other manoeuvre) | 10 mm cut: motor 4 "
             "named alone |", "|---|---|---|---|---|"]
    import flight_baselines as fb

    old, totals = fb.ONE_SIDED_K, {}
    try:
        for k in K_GRID:
            fb.ONE_SIDED_K = k
            t: dict = {}
            for _, subset in subsets:
                c, by_log = trim_subset_counts(logs, subset)
                ten = by_log.get(TEN_MM)
                c["ten"] = int(ten is not None and ten.status == "fault" and ten.motors == TEN_MM_MOTOR)
                for key, v in c.items():
                    t[key] = t.get(key, 0) + v
            totals[k] = t
            lines.append(f"| {k:g}{' (the rule)' if k == old else ''} | {t['alone']}/{t['named_cuts']} | {t['wrong']} | "
                         f"{t['flag_same']}/{t['healthy_same']} / {t['flag_other']}/{t['healthy_other']} | "
                         f"{t['ten']}/{len(subsets)} |")
    finally:
        fb.ONE_SIDED_K = old
    return "\n".join(lines), totals


def report(logs: dict) -> str:
    subsets = fs.training_subsets(list(logs))
    rows = scorings(logs, subsets)
    healthy = healthy_unseen(rows)
    trim_z = np.array([h["trim_z"] for h in healthy])
    level_z = np.array([[h["level"][c]["z"] for c in sorted(h["level"])] for h in healthy])
    rms_t, per_t, rate_t = false_flag_rate(trim_z, ONE_SIDED_K)
    shares = [h["level"][c]["share"] for h in healthy for c in h["level"]]
    budget = 1.0 - (1.0 - float(np.mean(shares))) ** level_z.shape[1]
    rms_q, per_q, _ = false_flag_rate(level_z, 3.0)
    # the rule's k at quadfdd's budget per flight, by the rule's healthy z spread per motor (bisection: the
    # rate falls as k grows)
    lo, hi = 0.0, 50.0
    for _ in range(60):
        k_at = (lo + hi) / 2.0
        lo, hi = (k_at, hi) if false_flag_rate(trim_z, k_at)[2] > budget else (lo, k_at)
    cut = [r for r in rows if r["log"] == TEN_MM]
    named_at = sum(float(r["trim_z"][TEN_MM_MOTOR[0] - 1]) > k_at for r in cut)
    flagged_at = sum(bool((h["trim_z"] > k_at).any()) for h in healthy)
    # the rule calibrated as quadfdd's level is: the training mean known to 1 + 1/n, a Student t quantile at
    # quadfdd's share per motor and flight with N − 1 + LEVEL_PRIOR_DF degrees of freedom
    named_cal, flagged_cal = calibrated_as_quadfdd(rows)
    likeliest = [r for r in cut if max(r["level"], key=lambda c: r["level"][c]["z"]) == TEN_MM_MOTOR[0]]
    # the stated chances checked on the healthy flights: a calibrated chance p falls below a on a share a of them
    p_healthy = np.array([h["level"][c]["p"] for h in healthy for c in h["level"]])
    checks = "; ".join(f"below {a:g} on {100 * float(np.mean(p_healthy < a)):.1f} %" for a in (0.1, 0.05, 0.01))
    ps = [r["level"][TEN_MM_MOTOR[0]]["p"] for r in cut]
    grid, _ = k_grid(logs, subsets)
    text = [margin_table(rows, subsets), "",
            f"Over the {len(healthy)} scorings of a healthy flight a model was not trained on (every subset, every "
            f"motor): the trim rule's z has a root mean square of {rms_t:.2f} (1 if its sd were a new flight's "
            f"spread; per motor {' / '.join(f'{v:.2f}' for v in per_t)}), so at k {ONE_SIDED_K:g} a healthy flight "
            f"flags with a rate near {100 * rate_t:.1f} % (each motor's normal tail at k over its root mean square); "
            f"quadfdd's level z has a root mean square of {rms_q:.2f} (per motor {' / '.join(f'{v:.2f}' for v in per_q)}) "
            f"and its quantile is set at {100 * budget:.2f} % a flight (the motors' shares of the budget). "
            f"At that rate the rule's k would be {k_at:.1f}: it would then name the 10 mm cut's motor 4 in "
            f"{named_at} of {len(cut)} subsets and flag {flagged_at} of {len(healthy)} healthy scorings. Calibrated as "
            "quadfdd's level is instead (its z over the square root of 1 + 1/n for the training mean of n flights, "
            "against a Student t quantile at quadfdd's share per motor and flight, with the flights less one plus "
            f"`LEVEL_PRIOR_DF` degrees of freedom), the rule would name it in {named_cal} of {len(cut)} and flag "
            f"{flagged_cal} of {len(healthy)}.",
            "",
            f"The 10 mm cut's motor 4 is quadfdd's likeliest motor (the largest level z) under {len(likeliest)} of "
            f"{len(cut)} models; the chance a healthy flight's level reaches its motor 4's, which the verdict "
            f"states, is {min(ps):.2g}-{max(ps):.2g} over them (the verdict's `likeliest`). On the healthy flights "
            f"a model was not trained on, that stated chance ({len(p_healthy)}: every motor of each) falls {checks} "
            "of them: a calibrated chance falls below a on a share a.", "",
            "The rule over its k, every subset:", "", grid]
    return "\n".join(text)


def main():
    import flight_data as fd

    if not fd.DATA.is_dir():
        sys.exit("../shared/data is absent")
    print(report(fs.load_logs()))


if __name__ == "__main__":
    main()
