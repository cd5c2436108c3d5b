"""Each flight default chosen by leave-one-log-out over every shared log, with its sensitivity.

Run from the repository root (needs ../shared/data)::

    PYTHONPATH=src python benchmarks/flight_cv.py
    PYTHONPATH=src python benchmarks/flight_cv.py --readme README.md [--only explain_s,block_s]

Every shared log is held out in turn and scored by a model trained on the other healthy flight of its
vehicle and manoeuvre (`benchmarks/flight_data.py` says which). One default at a time moves over its
grid, the others at their current value. The loss is what a pilot would accept, summed over the logs:

- a false ``fault`` on healthy flight (a healthy log, or an alarm more than 0.5 s before a labelled
  onset) costs `FALSE_FAULT`;
- a fault missed (a faulty log not ``fault``, or no alarm after its onset) costs `MISSED`;
- a wrong motor set on a documented motor-1 fault (not motor 1 alone) costs `WRONG_MOTORS`;
- ``inconclusive`` (or not scored) on a healthy log costs `INCONCLUSIVE`.

The chosen value is the grid value of least loss; on a tie, the current default if it is among the
best, else the best value nearest to it. A default that is not yet a FlightFDD option is swept by
patching its module constant, and the output says so.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import flight_data as fd  # noqa: E402

FALSE_FAULT, MISSED, WRONG_MOTORS, INCONCLUSIVE = 10.0, 5.0, 1.0, 1.0

#: grid of each default; RELATIVE ones are multiples of the current default (its unit may change)
#: (a part's parameter as FlightFDD.set_params names it: ``part__name``)
GRIDS = {
    "namer__explain_s": (0.05, 0.1, 0.15, 0.25, 0.5),
    "envelope_margin": (0.5, 0.75, 1.0, 1.5, 2.0),
    "min_r2": (0.05, 0.1, 0.2, 0.3, 0.5),
    "calibrator__block_s": (3.0, 4.0, 5.0, 7.5, 10.0),
    "alarm__slow_s": (None, 2.5, 5.0, 10.0, 15.0),
    "alarm__persistence_s": (0.05, 0.1, 0.2, 0.3, 0.5),
    "level_prior_df": (None, 2.0, 4.0, 8.0, 16.0, 32.0),
}
RELATIVE = {"envelope_margin"}


def grid(name: str) -> list:
    default = fd.current_default(name)
    values = list(GRIDS[name])
    if name in RELATIVE and isinstance(default, (int, float)):
        values = [round(default * v, 6) for v in values]
    if default not in values:
        values.append(default)
    return sorted(values, key=lambda v: (v is not None, v if v is not None else 0))


def short(case) -> str:
    """A column label for a case: "hover good 1", "straight 25mm", "SITL 3", "HIL 5", "px4"."""
    name = case.name.split(" (")[0]
    if name.startswith("TestCase_"):
        k, run = name.split("_")[1:3]
        return f"{'SITL' if run.startswith('1') else 'HIL'} {k}"
    if name.startswith("sample_px4"):
        return "px4"
    return name.replace(".BIN", "").replace("_good_prop_", " good ").replace("_cut_1", "").replace("_", " ")


def judge(case, score) -> tuple[float, str]:
    """(loss, verdict cell) of one held-out log."""
    what = fd.outcome(case, score)
    if score is None:
        return (INCONCLUSIVE if case.healthy else MISSED), "not scored"
    named = ",".join(map(str, score.components)) or "-"
    cell = f"fault {named}" if score.status == "fault" else score.status
    if what == "false fault":
        return FALSE_FAULT, cell + (" (alarm before onset)" if case.faulty else "")
    if what == "missed":
        return MISSED, cell
    if what == "inconclusive":
        return INCONCLUSIVE, cell
    if what == "found" and case.motors and tuple(score.components) != tuple(case.motors):
        return WRONG_MOTORS, cell
    return 0.0, cell


def evaluate(cases, name, value) -> tuple[float, list[str]]:
    with fd.setting(name, value) as options:
        total, cells = 0.0, []
        for case in cases:
            try:
                _, s = case.diagnose(**options)
            except Exception:  # noqa: BLE001 - a log that cannot be scored costs as inconclusive / missed
                s = None
            loss, cell = judge(case, s)
            total += loss
            cells.append(cell)
    return total, cells


def choose(values, losses, default):
    best = min(losses)
    tied = [v for v, l_ in zip(values, losses) if l_ == best]
    if default in tied:
        return default
    numeric = [v for v in tied if v is not None]
    if default is None or not numeric:
        return tied[0]
    return min(numeric, key=lambda v: abs(v - default))


def sensitivity(cases, name, shared: dict | None = None) -> str:
    """The sweep of `name`; `shared` keeps the all-defaults result, which every sweep holds once."""
    how = fd.how_settable(name)
    if how is None:
        return f"**{name}**: neither a FlightFDD option nor a known module constant here; skipped."
    default = fd.current_default(name)
    values = grid(name)
    shared = {} if shared is None else shared
    results = []
    for v in values:
        if v == default:
            if "defaults" not in shared:
                shared["defaults"] = evaluate(cases, name, v)
            results.append(shared["defaults"])
        else:
            results.append(evaluate(cases, name, v))
    losses = [r[0] for r in results]
    chosen = choose(values, losses, default)
    label = fd.setting_label(name)
    fmt = lambda v: "off" if v is None else f"{v:g}"  # noqa: E731
    head = f"| {name} | loss | " + " | ".join(short(c) for c in cases) + " |"
    lines = [f"**{label}** (current default {fmt(default)}):", "", head, "|---" * (len(cases) + 2) + "|"]
    for v, (loss, cells) in zip(values, results):
        mark = " (default)" if v == default else ""
        mark += " **chosen**" if v == chosen else ""
        lines.append(f"| {fmt(v)}{mark} | {loss:g} | " + " | ".join(cells) + " |")
    verdict = ("the current default is the CV choice" if chosen == default
               else f"the CV choice is {fmt(chosen)}, not the current default {fmt(default)}")
    spread = max(losses) - min(losses)
    tied = [fmt(v) for v, l_ in zip(values, losses) if l_ == min(losses) and v != chosen]
    tie = f", tied with {', '.join(tied)}" if tied else ""
    lines += ["", f"Chosen {fmt(chosen)} (loss {min(losses):g}{tie}; {verdict}); the loss varies by {spread:g} "
              "over the grid."]
    return "\n".join(lines)


def main(argv=None):
    from readme_tables import replace_sections

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--readme", type=Path, default=None)
    ap.add_argument("--only", default=None, help="Comma-separated defaults to sweep (default: all).")
    args = ap.parse_args(argv)
    if not fd.DATA.is_dir():
        sys.exit("../shared/data is absent")
    t0 = time.perf_counter()
    names = [n.strip() for n in args.only.split(",")] if args.only else list(GRIDS)
    unknown = [n for n in names if n not in GRIDS]
    if unknown:
        sys.exit(f"unknown default(s) {', '.join(unknown)}; choose from {', '.join(GRIDS)}")
    for n in names:
        if fd.how_settable(n) == "constant":
            print(f"note: {fd.setting_label(n)}", file=sys.stderr)
        elif fd.how_settable(n) is None:
            print(f"note: {n} is neither an option nor a known constant: skipped", file=sys.stderr)
    cache = fd.LogCache()
    cases = fd.all_cases(cache)
    parts = [f"Loss weights: false `fault` on healthy flight {FALSE_FAULT:g}, missed fault {MISSED:g}, wrong motor "
             f"set on a motor-1 fault {WRONG_MOTORS:g}, `inconclusive` on a healthy log {INCONCLUSIVE:g}; "
             f"{len(cases)} held-out logs, each scored by a model trained on the other healthy flight of its "
             "vehicle and manoeuvre."]
    shared = {}
    parts += [sensitivity(cases, n, shared) for n in names]
    body = "\n\n".join(parts)
    if args.readme is not None:
        replace_sections(args.readme, {"flight_cv": body})
    else:
        print(f"<!-- tables:flight_cv -->\n{body}\n<!-- /tables:flight_cv -->")
    print(f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)


if __name__ == "__main__":
    main()
