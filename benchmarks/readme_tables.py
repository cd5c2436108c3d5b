"""The README's result tables, generated from `quadfdd evaluate` output (never transcribed by hand).

    quadfdd evaluate --seeds 10 --runs 2 --healthy-runs 12 --json > evaluation.json
    quadfdd evaluate --seeds 40 --faults "" --methods residual,effectiveness --healthy-runs 12 --json > false_alarms.json
    PYTHONPATH=src python benchmarks/readme_tables.py evaluation.json [false_alarms.json] [--readme README.md] \
        [--reproduce-seeds 10]

Prints markdown tables (proportions with Clopper–Pearson 95 % intervals over every run of every seed
and severity; channel accuracy beside its chance level); with ``--readme`` it replaces the text
between ``<!-- tables:NAME -->`` and ``<!-- /tables:NAME -->`` markers of that file instead.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from quadfdd.fdd.budget.peak_limits import binomial_interval  # noqa: E402

FINE_SETS = (("residual", "residual"), ("paper", "paper"), ("effectiveness", "effectiveness"))


def ci(rate, n) -> str:
    """'0.95 [0.89, 0.98]' for a proportion over n runs ('–' when the method cannot answer)."""
    if rate is None:
        return "–"
    k = int(round(rate * n))
    lo, hi = binomial_interval(k, n)
    return f"{rate:.2f} [{lo:.2f}, {hi:.2f}]"


def _pooled(ev) -> dict:
    return {(r["method"], r["fault"]): r for r in ev["results"]["pooled"]}


def headline_table(ev) -> str:
    pooled = _pooled(ev)
    faults = ev["settings"]["faults"]
    lines = ["| method | detection | delay (samples) | channel acc (chance) | type acc | component acc | "
             "false alarms (runs) |", "|---|---|---|---|---|---|---|"]
    for method in ev["settings"]["methods"]:
        rows = [pooled[(method, f)] for f in faults if (method, f) in pooled]
        n = sum(r["n_runs"] for r in rows)

        def mean(key):
            vals = [(r[key], r["n_runs"]) for r in rows if r.get(key) is not None]
            return None if not vals or len(vals) < len(rows) else sum(v * w for v, w in vals) / sum(w for _, w in vals)

        delays = [r["mean_delay_samples"] for r in rows if r.get("mean_delay_samples") is not None]
        healthy = pooled.get((method, "healthy"), {})
        chance = mean("channel_chance")
        lines.append(
            f"| {method} | {ci(mean('detection_rate'), n)} | {sum(delays) / len(delays):.1f} | "
            f"{ci(mean('channel_accuracy'), n)} ({chance:.2f}) | {ci(mean('type_accuracy'), n)} | "
            f"{ci(mean('components_accuracy'), n)} | "
            f"{ci(healthy.get('false_alarm_rate'), healthy.get('n_runs', 0))} |")
    s = ev["settings"]
    lines.append("")
    lines.append(f"{s['n_seeds']} seeds ({s['seeds'][0]}..{s['seeds'][-1]}), severities "
                 f"{', '.join(f'{v:g}' for v in s['severities'])} x each fault's default size, {s['runs']} runs per "
                 f"seed, class and severity ({n // max(len(faults), 1)} runs per class), {s['healthy_runs']} held-out "
                 f"healthy runs per seed; false-alarm budget {s.get('false_alarm_rate')} per run. "
                 "Rates pooled over the fault classes, with 95 % Clopper–Pearson intervals.")
    return "\n".join(lines)


def class_table(ev) -> str:
    pooled = _pooled(ev)
    sets = [(m, name) for m, name in FINE_SETS if m in ev["settings"]["methods"]]
    head = ("| fault class | true channel | detection | delay (samples) | channel acc (chance) | "
            + " | ".join(f"component acc, {name}" for _, name in sets) + " |")
    lines = [head, "|" + "---|" * (5 + len(sets))]
    for fault in ev["settings"]["faults"]:
        r = pooled.get(("residual", fault)) or next(v for (m, f), v in pooled.items() if f == fault)
        n = r["n_runs"]
        truth = ", ".join(f"{k} {v}" for k, v in (r.get("true_channel") or {}).items()) or "–"
        cells = [ci(pooled.get((m, fault), {}).get("components_accuracy"), n) for m, _ in sets]
        lines.append(f"| {fault} | {truth} | {ci(r['detection_rate'], n)} | {r['mean_delay_samples'] or 0:.1f} | "
                     f"{ci(r['channel_accuracy'], n)} ({r['channel_chance']:.2f}) | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("Detection, delay and channel of the library default (`residual`: residual fine set, Eq. 12/13 contributions); component accuracy of the "
                 "three fine-level variable sets (`effectiveness` uses the body rates and commands alone).")
    return "\n".join(lines)


def false_alarm_table(fa) -> str:
    lines = ["| method | held-out healthy runs | run-level false-alarm rate [95 %] | budget | sample alarm rate |",
             "|---|---|---|---|---|"]
    for h in fa["results"]["headline"]:
        lo, hi = h["false_alarm_ci95"]
        lines.append(f"| {h['method']} | {h['healthy_runs']} | {h['false_alarm_rate']:.4f} [{lo:.4f}, {hi:.4f}] | "
                     f"{fa['settings'].get('false_alarm_rate')} | {h['sample_alarm_rate']:.3f} |")
    s = fa["settings"]
    lines.append("")
    lines.append(f"{s['n_seeds']} seeds ({s['seeds'][0]}..{s['seeds'][-1]}), {s['healthy_runs']} held-out healthy runs "
                 "each; every seed calibrates its own limits on its own 15 training runs."
                 + (" The methods share the detection stage (their fine levels differ), hence the same runs."
                    if len(fa["results"]["headline"]) > 1 else ""))
    return "\n".join(lines)


def replace_sections(path: Path, tables: dict) -> None:
    """Replace the text between ``<!-- tables:NAME -->`` and ``<!-- /tables:NAME -->`` of `path`."""
    text = path.read_text()
    for name, body in tables.items():
        pat = re.compile(rf"(<!-- tables:{name} -->\n).*?(\n<!-- /tables:{name} -->)", re.S)
        if not pat.search(text):
            sys.exit(f"{path} has no <!-- tables:{name} --> ... <!-- /tables:{name} --> markers")
        text = pat.sub(lambda m: m.group(1) + body + m.group(2), text)
    path.write_text(text)


def markdown(rows: list[dict]) -> str:
    cols = list(dict.fromkeys(k for r in rows for k in r))
    fmt = lambda v: "" if v is None else (f"{v:.2f}" if isinstance(v, float) else str(v))  # noqa: E731
    return "\n".join(["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
                     + ["| " + " | ".join(fmt(r.get(c)) for c in cols) + " |" for r in rows])


def reproduce_table(n_seeds: int) -> str:
    from quadfdd.app.reproduce import seed_spread
    from quadfdd.report.build import seed_table

    rows = seed_table(seed_spread(range(n_seeds)))
    return (markdown(rows) + f"\n\n`quadfdd reproduce --seeds {n_seeds}` (the paper's experiment on seeds "
            f"0..{n_seeds - 1}: 15 training runs, 15 held-out healthy, 12 Fault A and 12 Fault B runs per seed); "
            "every run of every seed pooled, 95 % Clopper–Pearson interval, and the range of the per-seed rates.")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("evaluation", type=Path)
    ap.add_argument("false_alarms", type=Path, nargs="?")
    ap.add_argument("--readme", type=Path, default=None)
    ap.add_argument("--reproduce-seeds", type=int, default=0, help="Also run reproduce's experiment on K seeds.")
    args = ap.parse_args(argv)
    ev = json.loads(args.evaluation.read_text())
    tables = {"headline": headline_table(ev), "classes": class_table(ev)}
    if args.reproduce_seeds:
        tables["reproduce"] = reproduce_table(args.reproduce_seeds)
    if args.false_alarms:
        tables["false-alarms"] = false_alarm_table(json.loads(args.false_alarms.read_text()))
    if args.readme:
        replace_sections(args.readme, tables)
    else:
        for name, body in tables.items():
            print(f"<!-- tables:{name} -->\n{body}\n<!-- /tables:{name} -->\n")


if __name__ == "__main__":
    main()
