"""The paper's Table 3 as `quadfdd model` finds it, over seeds: each term's measured nonlinearity degree,
its dynamic / analytic characteristics, the selector's method, the method fitted and the fit error.

Run from the project root::

    PYTHONPATH=src python3 benchmarks/table3_seeds.py [--seeds 10] [--docs docs/model-methods.md]

Per seed, exactly what ``quadfdd model --seed S`` fits (its defaults: 15 healthy runs of 3.08 s at
500 Hz, a 10 x 10 sweep, the lag terms by their held-out test), then for each term the mean over seeds
± the half-width of its 95 % t-interval, and how many seeds chose each method. ``--docs`` writes the
table between the ``<!-- tables:table3 -->`` markers of that file.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from hybrid_prediction import interval  # noqa: E402

NUMBERS = ("nonlinearity", "static R2", "ARX R2", "memory gap", "fit error")


def one_seed(seed: int, sweep: int) -> list[dict]:
    """The rows of `HybridModel.to_table` for the model ``quadfdd model --seed seed --sweep sweep`` fits."""
    from quadfdd.model.hybrid.hybrid_model import HybridModel
    from quadfdd.plant.experiment import make_dataset

    train = make_dataset(15, [], 0, samples=1541, seed=seed, log_rate=500.0)
    return HybridModel(sweep=sweep).fit(train).to_table()


def _counts(values) -> str:
    """'TSE 10' or 'SSI 7, TSFI 3' ('none' for no rule firing), most frequent first."""
    counts = Counter("none" if v is None else ("yes" if v is True else "no" if v is False else str(v)) for v in values)
    return ", ".join(f"{k} {n}" for k, n in counts.most_common())


def _number(values) -> str:
    v = np.asarray([np.nan if x is None else float(x) for x in values], dtype=float)
    if not np.all(np.isfinite(v)):
        return "–"
    mean, half = interval(v)
    return f"{float(mean):.3f} ± {float(half):.3f}"


def _span(values) -> str:
    """'4' or '3-4'."""
    lo, hi = min(values), max(values)
    return f"{lo}" if lo == hi else f"{lo}-{hi}"


def table(per_seed: list[list[dict]], sweep: int) -> str:
    """Markdown: one row per term, over every seed."""
    terms = [r["term"] for r in per_seed[0]]
    cols = ["term", "channel", *NUMBERS[:4], "dynamic", "analytic", "selected", "fitted", "paper", NUMBERS[4]]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for i, term in enumerate(terms):
        rows = [seed_rows[i] for seed_rows in per_seed]
        assert all(r["term"] == term for r in rows), "the terms differ between seeds"
        cells = [term, rows[0]["channel"], *(_number([r[c] for r in rows]) for c in NUMBERS[:4]),
                 _counts(r["dynamic"] for r in rows), _counts(r["analytic"] for r in rows),
                 _counts(r["selected"] for r in rows), _counts(r["method"] for r in rows),
                 rows[0]["paper_method"] or "(not in the paper)", _number([r["fit error"] for r in rows])]
        lines.append("| " + " | ".join(cells) + " |")
    agree = [sum(r["agrees"] for r in seed_rows if r["paper_method"]) for seed_rows in per_seed]
    n_paper = sum(1 for r in per_seed[0] if r["paper_method"])
    lines.append("")
    lines.append(f"Over {len(per_seed)} seeds (`benchmarks/table3_seeds.py`: what `quadfdd model` fits for each seed, 15 healthy runs "
                 f"of 3.08 s at 500 Hz, a {sweep} x {sweep} sweep): numbers are the mean ± the half-width of the 95 % "
                 "t-interval; the characteristic and method columns count the seeds. The selector agrees with the "
                 f"paper for {_span(agree)} of its {n_paper} terms. Fit error: the term model's relative RMS error on "
                 "the training runs against the term's true value; above 1, the model does worse than predicting zero "
                 "(the body terms' first-order Taylor expansion about the operating point, where the rates and so "
                 "the terms are zero: the README's selector table sets every method against it).")
    return "\n".join(lines)


def main(argv=None):
    from readme_tables import replace_sections

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--sweep", type=int, default=10)
    ap.add_argument("--docs", type=Path, default=None)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    per_seed = []
    for seed in range(args.seeds):
        per_seed.append(one_seed(seed, args.sweep))
        print(f"seed {seed} done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    body = table(per_seed, args.sweep)
    print(body)
    if args.docs:
        replace_sections(args.docs, {"table3": body})


if __name__ == "__main__":
    main()
