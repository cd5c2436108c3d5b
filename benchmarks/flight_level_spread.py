"""What sets the spread of quadfdd's level test, and whether an honestly calibrated alternative names the 10 mm cut.

Run from the repository root (needs ../shared/data; `benchmarks/flight_baselines.py --readme README.md` writes
its table, ``tables:level_spread``)::

    PYTHONPATH=src python benchmarks/flight_level_spread.py

quadfdd names a motor on its *level*: the mean of its own loss over the scored flight (`motor_evidence`) against
`level_limit`, the healthy mean plus a Student t quantile times √(σ_w² min(1, w/T) + τ²(1 + 1/N)), with τ, the
flight-to-flight spread, estimated per motor from the N training flights' means and never below σ_w, the spread
of a window's mean within a flight (the physical floor). Every training subset's model scores every ArduPilot
log; each alternative below changes one part of that test, the others kept, and is measured on the same
scorings (what-ifs, none adopted):

- **spread known exactly**: a normal quantile instead of the Student t (`LEVEL_PRIOR_DF` None);
- **τ pooled over the motors**: one flight-to-flight variance for the four motors of a symmetric airframe (the
  mean of their τ², 3(N − 1) degrees of freedom: the four shares sum to a constant), each motor's floor kept;
- **τ and σ_w pooled**: the floor pooled too;
- **the middle of the flight**: the level over the centred half (or 70 %) of the scored flight, the steady
  stretch the trim rule reads, calibrated on the same stretch of the training flights (their scored own loss in
  blocks of the window, `calibrate_motors`; the row "recomputed" is the whole flight calibrated that way, the
  reference of those rows); the steadier half of the samples, chosen by the collective command's spread over
  `STEADY_S` about each (no one motor's), calibrated the same way; and the middle's level against the whole
  flight's spread.

Columns: the 10 mm cut's motor 4 over its level limit and the likeliest (of 15 models), the 25 mm cuts' motor 1
over its limit (of 30), another motor of a 25 mm cut over its limit, a healthy flight not trained on with any
motor over its limit (of 28), and the stated chance a healthy level reaches a healthy flight's (112: every motor
of each) below 0.05 and 0.01 (calibrated: on a share 0.05 and 0.01 of them), with the root mean square of the
healthy motor-4 level z (1 if its spread were a new flight's). The cross-validated loss is `flight_subsets`' (a
25 mm cut's motor 1 not over its limit, a wrong motor, a healthy flight flagged: each 1). This is the level test
alone; the verdict also needs the motor's trailing mean over its own limit (the default's 10 mm count is the
verdict's too).

Then what binds: how often the floor σ_w, not τ, sets the between-flight spread; and, without any model, each
flight's motor shares of the commands in the middle of the flight (the trim rule's ratios), the healthy flights'
flight-to-flight spread per motor with Bartlett's test of equal variances, and where the 10 mm cut's motor 4
lies among them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import flight_subsets as fs  # noqa: E402
from flight_baselines import TEN_MM, TEN_MM_MOTOR, commands, segment_rows  # noqa: E402

#: the motor stage's variable names `calibrate_motors` groups by motor (one own-loss column per motor)
OWN = tuple(f"r_trim{c}" for c in (1, 2, 3, 4))


def collect(logs: dict, subsets) -> list[dict]:
    """Per subset: its model's per-motor calibration, and per log the scored own loss of every motor (t, (n, 4)),
    the levels over the flight and the scored span."""
    from quadfdd.fdd.motor_evidence import motor_groups, own_evidence
    from quadfdd.flight.model import FlightFDD

    out = []
    for _, subset in subsets:
        model = FlightFDD().fit([logs[n] for n in subset])
        groups = motor_groups(model.fdd_.variables_["motor"])
        rec = {"subset": subset, "motors": {int(c): r for c, r in model.fdd_.calibration_["motors"].items()}, "logs": {}}
        for name, log in logs.items():
            sc = model.scorer()
            sc.update({c: log.frame[c].to_numpy() for c in log.frame.columns})
            sc.close()
            own = own_evidence(np.array(sc.series["motor_x"]), groups)
            rec["logs"][name] = {"t": np.array(sc.series["t"]), "own": np.column_stack([own[c] for c in sorted(own)]),
                                 "level": np.array([sc.rules.motor_flight_levels[c] for c in sorted(own)]),
                                 "flight_s": float(sc.last_t - sc.first_t),
                                 "peaks": {int(c): float(v[0]) for c, v in sc.rules.motor_peaks.items()}}
            rec["logs"][name]["collective"] = collective(log, rec["logs"][name]["t"])
        out.append(rec)
    return out


#: the stretch "steady": the samples whose collective command's spread over this many seconds about them lies
#: below its median over the flight (the steadier half, chosen without looking at any one motor)
STEADY_S = 5.0


def collective(log, t: np.ndarray) -> np.ndarray:
    """The mean of the motors' normalised commands (`flight_baselines.commands`) at the times `t`."""
    return np.interp(t, log.frame["t"].to_numpy(dtype=float), commands(log.frame).mean(axis=1))


def steady(t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The rows whose collective command `u` varies least over `STEADY_S` about them (the steadier half)."""
    import pandas as pd

    n = max(int(round(STEADY_S / max(float(np.median(np.diff(t))), 1e-9))), 2)
    sd = pd.Series(u).rolling(n, center=True, min_periods=2).std().to_numpy()
    return sd <= np.nanmedian(sd)


def middle(f: dict, share) -> np.ndarray:
    """The rows of a scored log `f` in the stretch `share`: None every row, a number the centred share of its
    span, "steady" the steadier half (`steady`)."""
    from quadfdd.flight.baseline_rules import middle_rows

    if share is None:
        return np.ones(len(f["t"]), dtype=bool)
    return steady(f["t"], f["collective"]) if share == "steady" else middle_rows(f["t"], share)


def recalibrate(rec: dict, share: float | None) -> dict:
    """Each motor's calibration (`calibrate_motors`) from the training flights' scored own loss over the centred
    `share` of each (None: the whole), in blocks of the window, at the model's share of the budget."""
    from quadfdd.fdd.motor_evidence import calibrate_motors

    w = float(rec["motors"][1]["window_s"])
    xs, blocks, flights = [], [], []
    for i, name in enumerate(rec["subset"]):
        f = rec["logs"][name]
        keep = middle(f, share)
        t = f["t"][keep]
        xs.append(f["own"][keep])
        flights.append(np.full(len(t), i))
        blocks.append(i * 100000 + np.floor((t - t[0]) / w))
    budget = float(rec["motors"][1]["share_per_minute"]) * len(rec["motors"])
    return calibrate_motors(np.vstack(xs), OWN, np.concatenate(blocks), np.concatenate(flights), budget, w)


def taus(cal: dict) -> dict:
    n = int(cal[1]["n_flights"])
    return {c: float(np.std(list(r["flight_means"].values()), ddof=1)) if n >= 2 else 0.0 for c, r in cal.items()}


def pooled(cal: dict, floor_too: bool = False) -> tuple[dict, float | None]:
    """(the calibration with τ pooled over the motors, the prior degrees of freedom that count 3(N − 1) for it)."""
    import quadfdd.fdd.motor_evidence as me

    n = int(cal[1]["n_flights"])
    tp = float(np.sqrt(np.mean(np.square(list(taus(cal).values())))))
    wp = float(np.sqrt(np.mean([r["within_sd"] ** 2 for r in cal.values()])))
    out = {}
    for c, r in cal.items():
        w = wp if floor_too else r["within_sd"]
        out[c] = dict(r, within_sd=w, between_sd=max(tp, w) if n >= 2 else w,
                      within_df=r["within_df"] * (len(cal) if floor_too else 1))
    prior = None if me.LEVEL_PRIOR_DF is None else float(me.LEVEL_PRIOR_DF) + (2 * (n - 1) if n >= 2 else 0)
    return out, prior


#: the alternatives: label -> (the level's stretch share, how the calibration is made)
VARIANTS = (("quadfdd (the default)", None, "model"), ("spread known exactly (normal quantile)", None, "normal"),
            ("τ pooled over the motors", None, "pooled"), ("τ and σ_w pooled over the motors", None, "pooled both"),
            ("recomputed: the whole flight", None, "recomputed"), ("the middle half", 0.5, "recomputed"),
            ("the middle 70 %", 0.7, "recomputed"), ("the steadier half (collective command)", "steady", "recomputed"), ("the middle half, the whole flight's spread", 0.5, "mixed"))


def scorings(data: list[dict], share: float | None, how: str) -> list[dict]:
    """Every (subset, log) of `data` under one alternative: per motor the level z, its stated chance, passed."""
    import quadfdd.fdd.motor_evidence as me
    from quadfdd.monitoring.limits import t_tail

    old = me.LEVEL_PRIOR_DF
    rows = []
    try:
        for rec in data:
            prior = old
            if how in ("model", "normal"):
                cal = rec["motors"]
                prior = None if how == "normal" else old
            elif how.startswith("pooled"):
                cal, prior = pooled(rec["motors"], floor_too=how == "pooled both")
            elif how == "mixed":
                mid, whole = recalibrate(rec, share), recalibrate(rec, None)
                cal = {c: dict(whole[c], mean=mid[c]["mean"]) for c in whole}
            else:
                cal = recalibrate(rec, share)
            me.LEVEL_PRIOR_DF = prior
            for name, f in rec["logs"].items():
                keep = middle(f, share)
                t = f["t"][keep]
                stretch = (f["flight_s"] if share is None else float(t[-1] - t[0]) if share != "steady"
                           else float(len(t) * np.median(np.diff(f["t"]))))  # the seconds the stretch covers
                level = f["level"] if how in ("model", "normal") or how.startswith("pooled") else f["own"][keep].mean(axis=0)
                z, p, passed, q = [], [], [], []
                for c in sorted(cal):
                    spread, nu = me.level_spread(cal[c], stretch)
                    lim, _, quantile = me.level_limit(cal[c], stretch, f["flight_s"], (spread, nu))
                    q.append(quantile)
                    z.append((level[c - 1] - cal[c]["mean"]) / spread)
                    p.append(float(t_tail(z[-1], nu)))
                    passed.append(bool(level[c - 1] > lim))
                rows.append({"subset": rec["subset"], "log": name, "trained_on": name in rec["subset"],
                             "z": np.array(z), "p": np.array(p), "passed": np.array(passed), "q": np.array(q),
                             "budget": 1.0 - (1.0 - share_of(cal, f["flight_s"])) ** len(cal)})
    finally:
        me.LEVEL_PRIOR_DF = old
    return rows


def share_of(cal: dict, flight_s: float) -> float:
    """A motor's share of the budget over a flight of `flight_s` s (`level_limit`)."""
    return float(np.mean([r["share_per_minute"] for r in cal.values()])) * flight_s / 60.0


def implied_rate(healthy: list[dict]) -> float:
    """The rate a healthy flight passes the level test, from how far the healthy flights' level z reach per
    motor: each motor's normal tail at its mean quantile over its z's root mean square (`flight_trim_margin`)."""
    from quadfdd.monitoring.limits import normal_tail

    z, q = np.array([r["z"] for r in healthy]), np.array([r["q"] for r in healthy])
    rms, k = np.sqrt(np.mean(np.square(z), axis=0)), q.mean(axis=0)
    return 1.0 - float(np.prod([1.0 - float(normal_tail(a / b)) for a, b in zip(k, rms)]))


def totals(rows: list[dict]) -> dict:
    healthy = [r for r in rows if r["log"] not in fs.CUT_MOTOR and not r["trained_on"]]
    ten = [r for r in rows if r["log"] == TEN_MM]
    m = TEN_MM_MOTOR[0] - 1
    cuts = [r for r in rows if fs.CUT_MOTOR.get(r["log"]) == (1,)]
    p = np.concatenate([r["p"] for r in healthy])
    named = [r for r in ten if bool(r["passed"][m]) and int(np.argmax(r["z"])) == m]
    hover = [r for r in ten if all(fs.manoeuvre(n) == "hover" for n in r["subset"])]
    t = {"ten": len(named), "tens": len(ten), "hovers": len(hover),
         "ten_hover": sum(all(fs.manoeuvre(n) == "hover" for n in r["subset"]) for r in named),
         "cut": sum(bool(r["passed"][0]) for r in cuts), "cuts": len(cuts),
         "wrong": sum(bool(r["passed"][1:].any()) for r in cuts),
         "flagged": sum(bool(r["passed"].any()) for r in healthy), "healthy": len(healthy),
         "p05": float(np.mean(p < 0.05)), "p01": float(np.mean(p < 0.01)), "n_p": len(p),
         "rms4": float(np.sqrt(np.mean([r["z"][m] ** 2 for r in healthy]))), "rate": implied_rate(healthy),
         "rms": np.sqrt(np.mean(np.square([r["z"] for r in healthy]), axis=0)),
         "budget": float(np.mean([r["budget"] for r in healthy]))}
    t["loss"] = (t["cuts"] - t["cut"]) + t["wrong"] + t["flagged"]
    return t


def variants_table(data: list[dict]) -> tuple[str, dict]:
    lines = ["| level test | 10 mm cut: motor 4 over its limit | 25 mm cuts: motor 1 over its limit | wrong motors | "
             "healthy flagged | stated chance below 0.05 / 0.01 | healthy motor-4 level z (root mean square) | "
             "implied false-flag rate a flight (the budget) | cross-validated loss |", "|---|---|---|---|---|---|---|---|---|"]
    out = {}
    for label, share, how in VARIANTS:
        t = out[label] = totals(scorings(data, share, how))
        lines.append(f"| {label} | {t['ten']}/{t['tens']} | {t['cut']}/{t['cuts']} | {t['wrong']} | "
                     f"{t['flagged']}/{t['healthy']} | {100 * t['p05']:.1f} % / {100 * t['p01']:.1f} % of {t['n_p']} | "
                     f"{t['rms4']:.2f} | {100 * t['rate']:.2f} % ({100 * t['budget']:.2f} %) | {t['loss']} |")
    return "\n".join(lines), out


def floor_binds(data: list[dict]) -> tuple[int, int, list, list]:
    """(motor entries of multi-flight models whose τ lies below the floor σ_w, such entries, motor 4's σ_w
    range, the other motors')."""
    n = below = 0
    w4, wo = [], []
    for rec in data:
        cal = rec["motors"]
        for c, tau in taus(cal).items():
            (w4 if c == 4 else wo).append(cal[c]["within_sd"])
            if int(cal[c]["n_flights"]) >= 2:
                n += 1
                below += tau < cal[c]["within_sd"]
    return below, n, w4, wo


def shares_table(logs: dict) -> tuple[str, dict]:
    """Each flight's motor shares of the commands in the middle of the flight (the trim rule's ratios, %), and
    the healthy flights' flight-to-flight spread per motor with Bartlett's test of equal variances."""
    from scipy import stats

    from quadfdd.flight.baseline_rules import middle_rows, trim_ratios

    lines = ["| log | motor 1 / 2 / 3 / 4 share of the commands in the middle of the flight (%) |", "|---|---|"]
    shares = {}
    for name, log in logs.items():
        rows = segment_rows(log)
        t, u = rows["t"].to_numpy(), commands(rows)
        shares[name] = 100.0 * trim_ratios(u[middle_rows(t)])
        lines.append(f"| {Path(name).stem} | " + " / ".join(f"{v:.1f}" for v in shares[name]) + " |")
    healthy = np.array([v for n, v in shares.items() if n not in fs.CUT_MOTOR])
    sd = healthy.std(axis=0, ddof=1)
    bart = stats.bartlett(*healthy.T)
    cut = shares[TEN_MM][TEN_MM_MOTOR[0] - 1]
    m = TEN_MM_MOTOR[0] - 1
    facts = {"sd": sd, "n": len(healthy), "bartlett_p": float(bart.pvalue), "ratio": float((sd.max() / sd.min()) ** 2),
             "cut_z": float((cut - healthy[:, m].mean()) / sd[m]), "above_top": float(cut - healthy[:, m].max()),
             "top": max((n for n in shares if n not in fs.CUT_MOTOR), key=lambda n: shares[n][m]),
             "healthy_range": (float(healthy[:, m].min()), float(healthy[:, m].max())), "cut": float(cut)}
    return "\n".join(lines), facts


def nearest_healthy(rows: list[dict]) -> tuple[float, str, tuple]:
    """(the largest healthy motor-4 level z, its log, its subset) under the default."""
    m = TEN_MM_MOTOR[0] - 1
    healthy = [r for r in rows if r["log"] not in fs.CUT_MOTOR and not r["trained_on"]]
    best = max(healthy, key=lambda r: r["z"][m])
    return float(best["z"][m]), best["log"], best["subset"]


def quantile_of_all(data: list[dict]) -> float:
    """The Student t quantile of motor 4's level test on the 10 mm cut under the model of every healthy flight."""
    from quadfdd.fdd.motor_evidence import level_limit

    rec = max(data, key=lambda r: len(r["subset"]))
    f = rec["logs"][TEN_MM]
    return float(level_limit(rec["motors"][TEN_MM_MOTOR[0]], f["flight_s"], f["flight_s"])[2])


def naming_models(rows: list[dict]) -> str:
    """A sentence on the models whose level test names the 10 mm cut's motor 4: their manoeuvres, and how near
    the healthy flights of the cut's manoeuvre (not trained on) come on motor 4 under them."""
    m = TEN_MM_MOTOR[0] - 1
    named = [r for r in rows if r["log"] == TEN_MM and r["passed"][m] and int(np.argmax(r["z"])) == m]
    if not named:
        return "No model's level test names the 10 mm cut's motor 4."
    kinds = {fs.manoeuvre(n) for r in named for n in r["subset"]}
    near = [(float(h["z"][m]), float(h["q"][m]), float(r["z"][m])) for r in named for h in rows
            if h["subset"] == r["subset"] and h["log"] not in fs.CUT_MOTOR and not h["trained_on"]
            and fs.manoeuvre(h["log"]) == fs.manoeuvre(TEN_MM)]
    z, q, cut = max(near) if near else (float("nan"),) * 3
    grown = [r for r in rows if r["log"] == TEN_MM and any(
        set(n["subset"]) < set(r["subset"]) and len(r["subset"]) == len(n["subset"]) + 1
        and fs.manoeuvre(next(x for x in r["subset"] if x not in n["subset"])) == fs.manoeuvre(TEN_MM) for n in named)]
    still = sum(any(r is x for x in named) for r in grown)
    return (f"The models whose level test names it ({', '.join(fs.label(r['subset']) for r in named)}) hold "
            f"{' and '.join(sorted(kinds))} flights only; under them a healthy {fs.manoeuvre(TEN_MM)} flight's motor 4 "
            f"reaches up to {z:.1f} level spreads (the quantile {q:.1f}, the cut {cut:.1f} there). A "
            f"{fs.manoeuvre(TEN_MM)} flight added to them widens motor 4's spread by what those flights vary: of the "
            f"{len(grown)} models made so, {still} name{'s' if still == 1 else ''} the cut on its level, the breaks of "
            "monotonicity `flight_subsets` counts when a flight of a manoeuvre the model did not hold joins.")


def rms(t: dict) -> str:
    return " / ".join(f"{v:.2f}" for v in t["rms"])


def report(logs: dict) -> str:
    subsets = fs.training_subsets(list(logs))
    data = collect(logs, subsets)
    table, t = variants_table(data)
    below, n, w4, wo = floor_binds(data)
    shares, f = shares_table(logs)
    rows = scorings(data, None, "model")
    z_top, log_top, sub_top = nearest_healthy(rows)
    breaks = naming_models(rows)
    default, normal, both = t[VARIANTS[0][0]], t[VARIANTS[1][0]], t[VARIANTS[3][0]]
    ten = [float(r["z"][TEN_MM_MOTOR[0] - 1]) for r in rows if r["log"] == TEN_MM]
    honest = [v for v in t.values() if v["flagged"] == 0 and v["p01"] <= default["p01"] and v["rate"] <= v["budget"]
              and v["cut"] == v["cuts"] and v["wrong"] == 0]
    best_clean = max((v["ten"] for v in honest), default=0)
    half, calm = t["the middle half"], t["the steadier half (collective command)"]
    sd = " / ".join(f"{v:.1f}" for v in f["sd"])
    q_all = quantile_of_all(data)
    passes = [rec for rec in data if rec["logs"][TEN_MM]["peaks"][TEN_MM_MOTOR[0]] > 1.0]
    window_gate = len(passes)
    hover_gate = sum(all(fs.manoeuvre(n) == "hover" for n in rec["subset"]) for rec in passes)
    text = [table, "",
            f"What binds: τ lies below its floor σ_w in {below} of {n} motor entries of the models of two or more "
            f"flights, so the floor, not the per-motor estimate of τ, sets the between-flight spread, and pooling τ "
            f"over the motors moves little; motor 4's σ_w is {100 * min(w4):.1f}-{100 * max(w4):.1f} % of thrust, "
            f"the other motors' {100 * min(wo):.1f}-{100 * max(wo):.1f} % (its own loss varies most within a flight). "
            f"Known exactly, the spread's normal quantile names the 10 mm cut's motor 4 in {normal['ten']} of "
            f"{normal['tens']} models ({normal['ten_hover']} of the {normal['hovers']} of hover flights alone) and "
            f"flags {normal['flagged']} healthy flight: the healthy {Path(log_top).stem} "
            f"reaches {z_top:.1f} level spreads on motor 4 under the model of {fs.label(sub_top)}, while the cut's "
            f"motor 4 reaches {min(ten):.1f}-{max(ten):.1f} over the 15 models. Left out of training, the healthy "
            f"flights' level z have a root mean square per motor of {rms(default)} (1 if each motor's spread were a "
            f"new flight's): motor 4 varies from flight to flight more than the others, so one spread for the four "
            f"(τ and σ_w pooled: {rms(both)}) is narrowest where the healthy levels already reach furthest. Every alternative that keeps the 25 mm "
            f"cuts, no wrong motor, no healthy flag and the stated chance's calibration names it in at most "
            f"{best_clean} of 15 on its level (the default {default['ten']}). The middle half names it in "
            f"{half['ten']} and ties the default's cross-validated loss; the healthy levels' reach puts its false flags "
            f"at {100 * half['rate']:.2f} % of flights (the budget {100 * half['budget']:.2f} %, the default "
            f"{100 * default['rate']:.2f} %), but it states chances the healthy flights beat: below 0.01 on "
            f"{100 * half['p01']:.1f} % of them (the default {100 * default['p01']:.1f} %), the steady middle's blocks "
            f"varying less than the flights do; the steadier half by the collective command names it in "
            f"{calm['ten']}, at {100 * calm['rate']:.2f} % of flights, {'over' if calm['rate'] > calm['budget'] else 'within'} "
            f"the budget. It is not adopted: a tie broken by the 10 mm count would be tuning, "
            f"and by itself it would not change the verdict, which also needs the motor's trailing mean over its own limit, "
            f"which the 10 mm cut's motor 4 passes under {window_gate} of 15 models ({hover_gate} of them of hover flights alone).", "",
            breaks, "",
            "Without a model: each flight's motor shares of the commands in the middle of the flight (the trim "
            "rule's ratios):", "", shares, "",
            f"Over the {f['n']} healthy flights the shares' flight-to-flight sd per motor is {sd} points (the largest "
            f"variance {f['ratio']:.0f} times the smallest; Bartlett's test of equal variances p {f['bartlett_p']:.2f}, "
            f"3 degrees of freedom a motor: too few flights to tell, and the shares sum to a constant). Motor 4's "
            f"healthy shares span {f['healthy_range'][0]:.1f}-{f['healthy_range'][1]:.1f} % (highest "
            f"{Path(f['top']).stem}); the 10 mm cut's is {f['cut']:.1f} %, {f['above_top']:.1f} points over the highest "
            f"healthy flight and {f['cut_z']:.1f} healthy flight-to-flight sd over their mean, where the quantile of "
            f"quadfdd's level test under the model of all four ({q_all:.1f}, with the training mean's own uncertainty "
            f"√(1 + 1/4)) asks {q_all * np.sqrt(1.25):.1f}: the physics of these flights, not the estimate of τ, keeps "
            "the cut inside the healthy flights' spread."]
    return "\n".join(text)


def main():
    import flight_data as fd

    if not fd.DATA.is_dir():
        sys.exit("../shared/data is absent")
    print(report(fs.load_logs()))


if __name__ == "__main__":
    main()
