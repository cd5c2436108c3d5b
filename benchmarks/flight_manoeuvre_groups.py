"""What-if: the between-flight model with the manoeuvre made explicit, on every training subset of the shared
healthy flights. Would it keep the 10 mm cut that a straight-line model finds once a hover flight joins?

Run from the repository root (needs ../shared/data)::

    PYTHONPATH=src python benchmarks/flight_manoeuvre_groups.py
    PYTHONPATH=src python benchmarks/flight_manoeuvre_groups.py --readme README.md   # tables:manoeuvre_groups

Each flight's manoeuvre is detected from the flight, not its name: the share of its steady segment at which
the EKF's horizontal speed (XKF1, which the scorer does not read: `flight_subsets.ground_speed`) exceeds
`flight_subsets.STATIONARY_MS`; over `MOVING_SHARE` it is a straight-line flight, else a hover. Then, per
motor, on the level test the verdict names a motor by (its level over the flight against `level_limit`):

- **pooled** (quadfdd today): one healthy mean over the training flights and their flight-to-flight spread;
- **grouped** (the what-if): each manoeuvre's training flights their own mean; the flight-to-flight spread
  pooled over the groups (each flight's distance from its group's mean, N − G degrees of freedom, at least
  the physical floor, the window's within-flight spread); a scored flight compared with its own
  manoeuvre's mean (with 1 + 1/n of its group), or, when the model holds none, not named: a manoeuvre the
  model never saw (or, the third variant, against every training flight as pooled).

Only the level test is recomputed (the verdict also needs a window over its limit); both use the same
calibration entries (`motor_evidence.calibrate_motors`, with their ``flight_means``) and the same quantile.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import flight_subsets as fs  # noqa: E402

#: a flight moving (EKF horizontal speed over `flight_subsets.STATIONARY_MS`) on more than this share of its
#: steady segment is a straight-line flight
MOVING_SHARE = 0.05
#: which motor each cut's level test must name (the 10 mm cut's is not documented: motor 4, the likeliest)
NAMED = {"hover_10mm_cut_1.BIN": 4, "hover_25mm_cut_1.BIN": 1, "straight_25mm_cut_1.BIN": 1}
#: the variants and their names
HOW = {"pooled": "Pooled (today)", "grouped": "Grouped, a never-seen manoeuvre not named",
       "grouped, unseen pooled": "Grouped, a never-seen manoeuvre against every training flight (pooled)"}


def detected_manoeuvre(name: str, log) -> tuple[str, float]:
    """(``hover`` or ``straight``, the share of the steady segment moving) of a shared ArduPilot log."""
    from flight_baselines import segment_rows

    t = segment_rows(log)["t"].to_numpy(dtype=float)
    ts, v = fs.ground_speed(name, log)
    moving = float(np.mean(np.interp(t, ts, v) > fs.STATIONARY_MS))
    return ("straight" if moving > MOVING_SHARE else "hover"), moving


def grouped_entry(r: dict, groups: dict, own: str) -> dict | None:
    """A calibration entry `r` of one motor with its mean and flight-to-flight spread taken per manoeuvre:
    `groups` flight id -> manoeuvre, `own` the scored flight's (None when no training flight flew it)."""
    means = {f: m for f, m in r["flight_means"].items()}
    mine = [m for f, m in means.items() if groups[f] == own]
    if not mine:
        return None
    labels = sorted(set(groups.values()))
    dev = [m - np.mean([x for g, x in means.items() if groups[g] == groups[f]]) for f, m in means.items()]
    dof = len(means) - len(labels)
    tau = float(np.sqrt(np.sum(np.square(dev)) / dof)) if dof > 0 else 0.0
    # n_flights sets 1 + 1/n (its group's) and the degrees of freedom N − 1 + prior: N − G + prior here
    return {**r, "mean": float(np.mean(mine)), "between_sd": max(tau, r["within_sd"]), "n_flights": len(mine),
            "level_df_flights": dof}


def level_test(level: float, r: dict, flight_s: float) -> tuple[float, float, bool]:
    """(level z, the quantile naming needs, named) of a motor's level over the flight (`level_limit`)."""
    import quadfdd.fdd.motor_evidence as me

    old = me.LEVEL_PRIOR_DF
    try:
        if "level_df_flights" in r:  # the spread is known to N − G flights: shift the prior by what N − 1 adds
            n = max(int(r["n_flights"]), 1)
            me.LEVEL_PRIOR_DF = (float(old) if old is not None else np.inf) + r["level_df_flights"] - (n - 1)
        lim, spread, q = me.level_limit(r, flight_s, flight_s)
    finally:
        me.LEVEL_PRIOR_DF = old
    return (level - r["mean"]) / spread, q, level > lim


def run(logs: dict) -> list[dict]:
    from quadfdd.flight.model import FlightFDD

    kinds = {n: detected_manoeuvre(n, log) for n, log in logs.items()}
    rows = []
    for _, subset in fs.training_subsets(list(logs)):
        model = FlightFDD().fit([logs[n] for n in subset])
        cal = {int(c): r for c, r in (model.fdd_.calibration_.get("motors") or {}).items()}
        ids = {str(i): kinds[logs_name][0] for i, logs_name in enumerate(subset)}
        for name, log in logs.items():
            if name in subset:
                continue
            scorer = model.scorer(keep_series=False)
            scorer.update({c: log.frame[c].to_numpy() for c in log.frame.columns})
            scorer.close()
            flight_s = float(scorer.last_t - scorer.first_t)
            out = {"subset": subset, "log": name, "kind": kinds[name][0], "pooled": {}, "grouped": {},
                   "grouped, unseen pooled": {}}
            for c, lev in scorer.rules.motor_flight_levels.items():
                r = cal[int(c)]
                out["pooled"][int(c)] = level_test(lev, r, flight_s)
                g = grouped_entry(r, ids, kinds[name][0])
                out["grouped"][int(c)] = None if g is None else level_test(lev, g, flight_s)
                out["grouped, unseen pooled"][int(c)] = out["grouped"][int(c)] or out["pooled"][int(c)]
            rows.append(out)
    return rows, kinds


def named(row, how) -> list[int]:
    return sorted(c for c, v in row[how].items() if v is not None and v[2])


def breaks(rows, how) -> tuple[list[str], list[str]]:
    """Where adding one healthy flight turned a cut's named motor (its level test) into none, or named a
    motor of a healthy flight: (the added flight's manoeuvre already trained, a new one)."""
    by = {(r["subset"], r["log"]): r for r in rows}
    same, new = [], []
    subsets = sorted({r["subset"] for r in rows}, key=lambda s: (len(s), s))
    for small in subsets:
        for big in subsets:
            if len(big) != len(small) + 1 or not set(small) < set(big):
                continue
            added = next(n for n in big if n not in small)
            for name in sorted({r["log"] for r in rows}):
                if (small, name) not in by or (big, name) not in by:
                    continue
                a, b = named(by[(small, name)], how), named(by[(big, name)], how)
                lost = name in NAMED and NAMED[name] in a and NAMED[name] not in b
                flagged = name not in NAMED and not a and b
                if lost or flagged:
                    what = f"{fs.label(small)} -> {fs.label(big)}: {Path(name).stem} {a or '-'} -> {b or '-'}"
                    (same if fs.manoeuvre(added) in {fs.manoeuvre(n) for n in small} else new).append(what)
    return same, new


def report(logs: dict) -> str:
    rows, kinds = run(logs)
    lines = ["| log | moving share of its steady segment | detected manoeuvre |", "|---|---|---|"]
    lines += [f"| {Path(n).stem} | {100 * s:.0f} % | {k} |" for n, (k, s) in kinds.items()]
    lines += ["", "| trained on | 10 mm cut, motor 4: pooled level z (needs) | grouped | largest healthy level z, "
              "pooled | grouped | level test names: 10 mm cut pooled / grouped | 25 mm cuts pooled / grouped |",
              "|---|---|---|---|---|---|---|"]
    fmt = lambda v: "never-seen manoeuvre" if v is None else f"{v[0]:.1f} ({v[1]:.1f})"  # noqa: E731
    total = {how: [0, 0, 0, 0] for how in HOW}
    for subset in sorted({r["subset"] for r in rows}, key=lambda s: (len(s), s)):
        mine = {r["log"]: r for r in rows if r["subset"] == subset}
        cut = mine.get("hover_10mm_cut_1.BIN")
        healthy = [r for n, r in mine.items() if n not in NAMED]
        big = {how: max((v[0] for r in healthy for v in r[how].values() if v is not None), default=None)
               for how in ("pooled", "grouped")}
        cells = []
        for how in HOW:
            ten = cut is not None and named(cut, how) == [4]
            quarter = [named(mine[n], how) == [1] for n in ("hover_25mm_cut_1.BIN", "straight_25mm_cut_1.BIN") if n in mine]
            flags = sum(bool(named(r, how)) for r in healthy)
            total[how] = [total[how][0] + ten, total[how][1] + sum(quarter), total[how][2] + len(quarter),
                          total[how][3] + flags]
            cells.append((ten, f"{sum(quarter)}/{len(quarter)}"))
        lines.append(f"| {fs.label(subset)} | {fmt(cut['pooled'][4]) if cut else '-'} | "
                     f"{fmt(cut['grouped'][4]) if cut else '-'} | "
                     + " | ".join("-" if big[h] is None else f"{big[h]:.1f}" for h in ("pooled", "grouped"))
                     + f" | {'4' if cells[0][0] else '-'} / {'4' if cells[1][0] else '-'} | {cells[0][1]} / {cells[1][1]} |")
    n_subsets = len({r["subset"] for r in rows})
    text = "\n".join(lines) + "\n\n"
    for how in HOW:
        same, new = breaks(rows, how)
        t = total[how]
        text += (f"**{HOW[how]}**, on the level test alone over {n_subsets} subsets: the 10 mm cut's motor 4 "
                 f"named in {t[0]}, a 25 mm cut's motor 1 in {t[1]} of {t[2]}, a healthy flight's motor in {t[3]} "
                 f"scorings; adding a healthy flight lost a named cut or named a healthy flight's motor {len(same)} "
                 f"time(s) when its manoeuvre was trained" + (f" ({'; '.join(same)})" if same else "")
                 + f", {len(new)} time(s) when it was new" + (f" ({'; '.join(new)})" if new else "") + ".\n\n")
    return text.rstrip()


def main(argv=None):
    import flight_data as fd

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--readme", type=Path)
    args = ap.parse_args(argv)
    if not fd.DATA.is_dir():
        sys.exit("../shared/data is absent")
    text = report(fs.load_logs())
    if args.readme:
        from readme_tables import replace_sections

        replace_sections(args.readme, {"manoeuvre_groups": text})
    print(text)


if __name__ == "__main__":
    main()
