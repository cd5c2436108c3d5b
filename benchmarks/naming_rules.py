"""How the fine level names components: the per-sample rule against the run-mean rules, chosen by
leave-one-seed-out cross-validation.

    PYTHONPATH=src python benchmarks/naming_rules.py [--seeds 10] [--readme README.md] [--json out.json]

Every seed fits `paper`, `paper-physics` and `residual` on its 15 healthy training runs (as `quadfdd
evaluate` does: the same derived seeds, runs and classes, 2 runs per class and severity 0.5, 1, 1.5) and
diagnoses the same runs under each naming rule of `quadfdd.fdd.namer.Namer`: ``sample`` (the
stage's per-sample contributions and the reconstruction stop), ``run-shift`` and ``run-t2`` (the run
means' loss-signed shifts or Eq. 12 contributions, naming the components within `run_share` of the
top) at each share of `SHARES`. For each method, each held-out seed's rule is the one with the best
component accuracy on the other seeds (ties: the earlier in `CANDIDATES`); the table gives every
candidate's accuracy over all seeds and the held-out accuracy of the cross-validated choice.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from readme_tables import ci, replace_sections  # noqa: E402

METHODS = ("paper", "paper-physics", "residual")
SHARES = (0.2, 0.3, 0.5, 0.7)
CANDIDATES = [("sample", None)] + [(rule, s) for rule in ("run-shift", "run-t2") for s in SHARES]
CLASSES = ("A", "B", "rotor:1", "rotor:2", "rotor:3", "rotor:4", "motor:1", "motor:2", "motor:3", "motor:4",
           "sensor:phi")
SEVERITIES = (0.5, 1.0, 1.5)
RUNS = 2


def label(rule, share) -> str:
    return rule if share is None else f"{rule} {share:g}"


def one_seed(seed: int) -> list[dict]:
    """Records (method, candidate, class, severity, type_ok, components_ok) of one seed's runs."""
    from quadfdd.core.threads import one_blas_thread
    from quadfdd.data.dataset import runs_of
    from quadfdd.plant.experiment import make_dataset
    from quadfdd.runs.metrics import labels_of, physical_channels, truth_of
    from quadfdd.runs.montecarlo import Unit, _n_sim, fault_size, fitted_methods, unit_seed
    from quadfdd.vehicle.params import HoverParams

    out = []
    with one_blas_thread():
        models, spread = fitted_methods(seed, 15, 155, METHODS)
        airframe = HoverParams().airframe
        for fault in CLASSES:
            for sev in SEVERITIES:
                unit = Unit(seed, fault, sev, RUNS, methods=METHODS)
                test = make_dataset(0, [fault], RUNS, samples=_n_sim(155), seed=unit_seed(unit),
                                    severity=fault_size(fault, sev), log_rate=500.0)
                labels = labels_of(test)
                truths = {int(r): truth_of(labels[int(r)], airframe, physical_channels(run, spread))
                          for r, run in runs_of(test)}
                for name, model in models.items():
                    model.namer.set_params(fine_rule="sample")
                    for d in model.diagnose(test):  # the run rules re-name from the same stages
                        t = truths[d.run]
                        for rule, share in CANDIDATES:
                            got = d if rule == "sample" else rename(model, d, rule, share)
                            out.append({"seed": seed, "method": name, "rule": label(rule, share), "fault": fault,
                                        "severity": sev, "type_ok": got.component_type == t["component_type"],
                                        "components_ok": sorted(got.components) == t["components"]})
    return out


def rename(model, diag, rule: str, share: float):
    """`diag` named again by a run rule from its own stages (as `Namer.fine` would with that rule)."""
    from quadfdd.fdd.namer import Namer
    from quadfdd.fdd.result import Diagnosis

    fine = {k: diag.stages[k] for k in ("motor", "rotor") if k in diag.stages}
    if not diag.detected or not fine or any(s.run_t2 is None for s in fine.values()):
        return diag  # no fine stage scored, or no run-level limit: the per-sample answer stands
    out = Diagnosis(run=diag.run, label=diag.label, detected=True, first_alarm=diag.first_alarm, delay=diag.delay,
                    stages=diag.stages)
    Namer(fine_rule=rule, run_share=share).fine_by_run(model, out, fine, rule)
    return out


def cross_validate(records: list[dict]) -> dict:
    """{method: {"candidates": {rule: (k, n)}, "chosen": {seed: rule}, "held_out": (k, n)}}."""
    out = {}
    seeds = sorted({r["seed"] for r in records})
    for method in METHODS:
        recs = [r for r in records if r["method"] == method]
        cands = [label(*c) for c in CANDIDATES]

        def acc(rule, keep):
            sel = [r["components_ok"] for r in recs if r["rule"] == rule and keep(r["seed"])]
            return sum(sel), len(sel)

        chosen, k_out, n_out = {}, 0, 0
        for s in seeds:
            best = max(cands, key=lambda c: (acc(c, lambda x: x != s)[0] / max(acc(c, lambda x: x != s)[1], 1),
                                             -cands.index(c)))
            chosen[s] = best
            k, n = acc(best, lambda x: x == s)
            k_out, n_out = k_out + k, n_out + n
        out[method] = {"candidates": {c: acc(c, lambda x: True) for c in cands}, "chosen": chosen,
                       "held_out": (k_out, n_out),
                       "type": {c: (sum(r["type_ok"] for r in recs if r["rule"] == c),
                                    sum(1 for r in recs if r["rule"] == c)) for c in cands}}
    return out


def table(cv: dict, n_seeds: int) -> str:
    cands = [label(*c) for c in CANDIDATES]
    lines = ["| method | " + " | ".join(cands) + " | cross-validated choice (held-out seeds) |",
             "|---|" + "---|" * (len(cands) + 1)]
    for method, res in cv.items():
        cells = [ci(k / n, n) for k, n in (res["candidates"][c] for c in cands)]
        picks = sorted(set(res["chosen"].values()), key=cands.index)
        k, n = res["held_out"]
        lines.append(f"| {method} | " + " | ".join(cells) + f" | {', '.join(picks)}: {ci(k / n, n)} |")
    n_runs = next(iter(cv.values()))["candidates"][cands[0]][1]
    lines.append("")
    lines.append(f"Component accuracy (named set equal to the true one) over {n_runs} faulty runs per method: "
                 f"{n_seeds} seeds, {len(CLASSES)} classes ({', '.join(CLASSES)}) x severities "
                 f"{', '.join(f'{s:g}' for s in SEVERITIES)} x {RUNS} runs, 95 % Clopper–Pearson intervals. The last "
                 "column: each seed's rule chosen on the other seeds (leave one seed out) and its accuracy on the "
                 "held-out seed, pooled. Generated by `benchmarks/naming_rules.py`.")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--readme", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        records = [r for recs in pool.map(one_seed, range(args.seeds)) for r in recs]
    cv = cross_validate(records)
    if args.json:
        args.json.write_text(json.dumps({"records": records, "cv": cv}, indent=1))
    body = table(cv, args.seeds)
    if args.readme:
        replace_sections(args.readme, {"naming": body})
    print(body)
    print(f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)


if __name__ == "__main__":
    main()
