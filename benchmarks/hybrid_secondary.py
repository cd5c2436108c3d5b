"""The paper's fine level with the hybrid model's secondary variables against the physics formulas'.

    quadfdd evaluate --seeds 10 --runs 2 --healthy-runs 12 --json > evaluation.json
    PYTHONPATH=src python benchmarks/hybrid_secondary.py evaluation.json [--readme README.md]

`paper` (``secondary="hybrid"``: the torques the stages monitor come from a `HybridModel` fitted on
each seed's healthy training runs) beside `paper-physics` (``secondary="physics"``: the plant's torque
formulas with Table 5's constants), per fault class: detection, delay, channel, type and component
accuracy with Clopper–Pearson 95 % intervals over every run of every seed and severity, and the
run-level false alarms at the budget. Then the term methods the hybrid model used: the model is
fitted again on each seed's training runs (the evaluation's, `montecarlo.training_seed`) and the
methods counted. With ``--readme`` the tables go between the ``<!-- tables:secondary -->`` markers.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from readme_tables import ci, replace_sections  # noqa: E402

PAIR = (("paper", "hybrid"), ("paper-physics", "physics"))
METRICS = (("detection_rate", "detection"), ("channel_accuracy", "channel acc"), ("type_accuracy", "type acc"),
           ("components_accuracy", "component acc"))


def comparison_table(ev: dict) -> str:
    pooled = {(r["method"], r["fault"]): r for r in ev["results"]["pooled"]}
    missing = [m for m, _ in PAIR if m not in ev["settings"]["methods"]]
    if missing:
        sys.exit(f"the evaluation has no method(s) {missing}: run 'quadfdd evaluate' with them")
    head = ["fault class", "delay (samples), hybrid / physics"] + [f"{label}, {name}" for _, label in METRICS
                                                                   for _, name in PAIR]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for fault in ev["settings"]["faults"]:
        rows = [pooled[(m, fault)] for m, _ in PAIR]
        n = rows[0]["n_runs"]
        delays = " / ".join(f"{r['mean_delay_samples'] or 0:.1f}" for r in rows)
        cells = [ci(r.get(key), n) for key, _ in METRICS for r in rows]
        lines.append(f"| {fault} | {delays} | " + " | ".join(cells) + " |")
    healthy = [pooled[(m, "healthy")] for m, _ in PAIR]
    n = healthy[0]["n_runs"]
    fa = " / ".join(ci(h["false_alarm_rate"], n) for h in healthy)
    s = ev["settings"]
    lines += ["", f"Run-level false alarms at the budget {s.get('false_alarm_rate')} ({n} held-out healthy runs), "
                  f"hybrid / physics: {fa}. {s['n_seeds']} seeds ({s['seeds'][0]}..{s['seeds'][-1]}), severities "
                  f"{', '.join(f'{v:g}' for v in s['severities'])} x each fault's default size, {s['runs']} runs per "
                  "seed, class and severity; 95 % Clopper–Pearson intervals. The detection stage (angles and "
                  "voltages) is the same in both, so are detection, delay and false alarms."]
    return "\n".join(lines)


def term_methods(seeds, train_runs: int, samples: int) -> str:
    """The method the hybrid model fitted to each term on each seed's training runs, counted."""
    from quadfdd.model.hybrid_secondary import HybridSecondaryVariables
    from quadfdd.plant.experiment import make_dataset
    from quadfdd.runs.montecarlo import SIM, training_seed

    factor = int(SIM["control_rate_hz"] / SIM["log_rate_hz"])
    methods, left_out = {}, Counter()
    for seed in seeds:
        train = make_dataset(train_runs, [], 0, samples=(samples - 1) * factor + 1, seed=training_seed(seed),
                             log_rate=SIM["control_rate_hz"])
        sec = HybridSecondaryVariables().fit(train)
        for term, method in sec.methods().items():
            methods.setdefault(term, Counter())[method] += 1
        left_out.update(sec.constant_.keys())
    lines = ["| term | method fitted (seeds) | monitored |", "|---|---|---|"]
    for term, counts in methods.items():
        col = {"body": "tau_b", "rotor": "tau_r"}[term.split("_")[0]] + "_" + term.split("_")[1]
        where = f"left out in {left_out[col]} seeds (constant on healthy runs)" if left_out[col] else "yes"
        lines.append(f"| {term} | {', '.join(f'{m} {k}' for m, k in counts.most_common())} | {where} |")
    lines += ["", f"The hybrid model fitted on each seed's {train_runs} healthy training runs (3 x 3 closed-loop "
                  "sweep for the nonlinearity measure, the Mamdani selector on the measured characteristics). "
                  "The body terms are Taylor-expanded at the training runs' mean rates (at zero rates a product of "
                  "rates has a zero value and a zero tangent); the yaw one, (Jxx - Jyy)·θ'·φ' with Jxx = Jyy "
                  "(Table 5), stays identically zero and is left out."]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("evaluation", type=Path)
    ap.add_argument("--readme", type=Path, default=None)
    args = ap.parse_args(argv)
    ev = json.loads(args.evaluation.read_text())
    s = ev["settings"]
    body = comparison_table(ev) + "\n\n" + term_methods(s["seeds"], s["train_runs"], s["samples"])
    print(body)
    if args.readme:
        replace_sections(args.readme, {"secondary": body})


if __name__ == "__main__":
    main()
