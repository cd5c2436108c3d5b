"""The false-alarm budget checked on held-out healthy flight: alarms per flight-minute, 95 % interval.

Run from the repository root (needs ../shared/data)::

    PYTHONPATH=src python benchmarks/flight_budget.py
    PYTHONPATH=src python benchmarks/flight_budget.py --readme README.md --docs docs/flight_scoring.md

Every healthy flight of ../shared/data is held out in turn and scored by a model trained on the other
healthy flight of its vehicle and manoeuvre (`benchmarks/flight_data.py` says which): the ArduPilot
good-propeller hover and straight-line flights, each RflyMAD log's flight before its onset, and the
PX4 SITL sample after its own first 4 s. An alarm is one persistent alarm episode of the detection
stage (fast or slow rule); the rate is their number over the scored minutes, with an exact Poisson
95 % interval, beside the budget the models were calibrated to. Flights whose model could not be
calibrated (too little healthy flight: verdict ``inconclusive``) alarm at the plain limits and are
counted apart. The verdicts are counted too: a false ``fault`` on a held-out healthy flight.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import flight_data as fd  # noqa: E402


def held_out(cache: fd.LogCache, **options) -> list[dict]:
    """One row per held-out healthy flight."""
    rows = []
    for case in fd.healthy_cases(cache):
        try:
            model, s = case.diagnose(**options)
        except Exception as exc:  # noqa: BLE001 - a flight that cannot be scored is listed, not dropped
            rows.append({"case": case, "error": str(exc).splitlines()[0]})
            continue
        cal = model.fdd_.calibration_
        rows.append({"case": case, "score": s, "calibrated": cal.get("status") == "calibrated",
                     "budget": cal.get("budget"), "alarms": fd.alarm_count(s), "minutes": fd.scored_minutes(s)})
    return rows


def _rate(rows) -> tuple[int, float, str]:
    k = sum(r["alarms"] for r in rows)
    t = sum(r["minutes"] for r in rows)
    if t <= 0:
        return k, t, "-"
    lo, hi = fd.poisson_interval(k, t)
    return k, t, f"{k / t:.3f} [{lo:.3f}, {hi:.3f}]"


def budget_table(rows, budget) -> str:
    from quadfdd.fdd.budget.peak_limits import binomial_interval

    lines = ["| vehicle / manoeuvre | held-out healthy flight | trained on | scored (min) | budget calibrated | "
             "alarms | alarms per flight-minute | verdict | motors named |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        c = r["case"]
        if "error" in r:
            lines.append(f"| {c.group} | {c.name} | {c.trained_on} | - | - | - | - | not scored: {r['error']} | - |")
            continue
        s = r["score"]
        lines.append(f"| {c.group} | {c.name} | {c.trained_on} | {r['minutes']:.2f} | {'yes' if r['calibrated'] else 'no'} "
                     f"| {r['alarms']} | {r['alarms'] / max(r['minutes'], 1e-9):.3f} | {s.status} | {fd.motors(s)} |")
    ok = [r for r in rows if "error" not in r]
    cal = [r for r in ok if r["calibrated"]]
    plain = [r for r in ok if not r["calibrated"]]
    k, t, rate = _rate(cal)
    false_fault = sum(r["score"].status == "fault" for r in ok)
    lo, hi = binomial_interval(false_fault, len(ok))
    lines += ["", f"**Calibrated models** ({len(cal)} held-out flights, {t:.1f} flight-minutes): {k} alarm(s), "
              f"{rate} per flight-minute (exact Poisson 95 % interval) against a budget of {budget:g}."]
    if t > 0:
        _, hi0 = fd.poisson_interval(0, t)
        lines[-1] += (f" With this much flight even zero alarms bound the rate only below {hi0:.2f} per minute: "
                      f"an upper bound at {budget:g} takes {fd.poisson_interval(0, 1.0)[1] / budget:.0f} alarm-free "
                      "flight-minutes.")
    if plain:
        kp, tp, ratep = _rate(plain)
        lines.append(f"Uncalibrated models (too little healthy flight; verdict `inconclusive`, plain 99 % limits): "
                     f"{len(plain)} flight(s), {tp:.1f} minutes, {kp} alarm(s), {ratep} per minute.")
    lines.append(f"Verdicts: {false_fault} false `fault` in {len(ok)} held-out healthy flights "
                 f"(95 % interval {lo:.2f}-{hi:.2f})"
                 + (f"; {len(rows) - len(ok)} flight(s) not scored." if len(ok) < len(rows) else "."))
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
    rows = held_out(cache)
    table = budget_table(rows, fd.flight_params()["calibrator__false_alarm_rate"])
    for path in (args.readme, args.docs):
        if path is not None:
            replace_sections(path, {"budget": table})
    if args.readme is None and args.docs is None:
        print(f"<!-- tables:budget -->\n{table}\n<!-- /tables:budget -->")
    print(f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)


if __name__ == "__main__":
    main()
