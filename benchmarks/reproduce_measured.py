"""The paper's experiment on Table 5's plant and on the rig-matched plant (`--params measured`), side by side.

    PYTHONPATH=src python benchmarks/reproduce_measured.py [--seeds 10] [--readme README.md]

`quadfdd reproduce --seeds K` (`app.reproduce.seed_spread`) with `table5` and with `measured`
(`quanser_hover_measured`: the gains, motor time constant and restoring moment identified on the
measured rig): per variant and group the rates pooled over every run of every seed with their
Clopper–Pearson 95 % intervals, the mean delay, and the methods the hybrid model fitted to each term
(Table 3's selection) over the seeds. With ``--readme`` the tables go between the
``<!-- tables:measured -->`` markers.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from quadfdd.app.reproduce import seed_spread  # noqa: E402
from quadfdd.report.build import seed_table  # noqa: E402
from quadfdd.vehicle.params import PARAM_PRESETS  # noqa: E402
from readme_tables import markdown, replace_sections  # noqa: E402

PLANTS = ("table5", "measured")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--readme", type=Path, default=None)
    args = ap.parse_args(argv)
    rows, selections = [], {}
    for plant in PLANTS:
        sel: dict = {}
        for row in seed_table(seed_spread(range(args.seeds), params=PARAM_PRESETS[plant](), selections=sel)):
            rows.append({"plant": plant, **row})
        selections[plant] = sel
        print(f"{plant}: done", file=sys.stderr)
    terms = list(next(iter(selections["table5"].values())))
    table3 = [{"term": t, **{plant: ", ".join(f"{m} {k}" for m, k in
                                              Counter(s[t] for s in selections[plant].values()).most_common())
                             for plant in PLANTS}} for t in terms]
    body = (markdown(rows) + "\n\n" + markdown(table3)
            + f"\n\nThe paper's experiment (15 training, 15 held-out healthy, 12 Fault A and 12 Fault B runs per seed) "
              f"on seeds 0..{args.seeds - 1}, on Table 5's plant and on the rig-matched one (`--params measured`); "
              "every run of every seed pooled, 95 % Clopper–Pearson interval and the range of the per-seed rates. "
              "The second table: the method the hybrid model (the 'paper' variant's secondary variables) fitted to "
              "each term, with the number of seeds (`benchmarks/reproduce_measured.py`).")
    print(body)
    if args.readme:
        replace_sections(args.readme, {"measured": body})


if __name__ == "__main__":
    main()
