"""The pipeline's modes that `quadfdd evaluate` does not run by default, measured beside its default.

    PYTHONPATH=src python benchmarks/modes.py [--seeds 10] [--readme README.md] [--json modes.json]

Each mode changes one part of the `residual` method (`quadfdd.runs.montecarlo.MODES`): the
contribution method (complete decomposition), the limits before the budget's calibration (the
paper's F and Jackson–Mudholkar forms), the centring (one global mean). Every method is fitted on the
same 15 healthy runs of each seed and scored on the same runs (`evaluate --runs 2 --healthy-runs 12`
over every fault class and severity); the table is `readme_tables.headline_table` of that result,
between the ``<!-- tables:modes -->`` markers with ``--readme``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from quadfdd.core.jsonutil import envelope  # noqa: E402
from quadfdd.runs.montecarlo import MODES, evaluate  # noqa: E402
from readme_tables import headline_table, replace_sections  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--readme", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None, help="Also write the evaluation's JSON here.")
    args = ap.parse_args(argv)
    result = evaluate(runs=2, seeds=args.seeds, healthy_runs=12, methods=("residual", *MODES),
                      progress=lambda n=1: print(".", end="", flush=True, file=sys.stderr))
    ev = envelope("evaluate", result.to_dict(runs=False))
    if args.json:
        args.json.write_text(json.dumps(ev, indent=1))
    table = headline_table(ev)
    if args.readme:
        replace_sections(args.readme, {"modes": table})
    print(table)


if __name__ == "__main__":
    main()
