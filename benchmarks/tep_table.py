"""The README's Tennessee Eastman table, written from `quadfdd tep` (never typed by hand).

    PYTHONPATH=src python3 benchmarks/tep_table.py [../shared/data/tep] [--readme README.md]

Runs the command's JSON output in this process (`quadfdd tep DATA --json`: `PCAMonitor` fitted on
d00.dat, every test set scored) and prints the control limits and the rows the README discusses: the
normal test set (false alarms), the faults IDV(1), IDV(4) (found by SPE only, through the reactor
cooling water) and IDV(11), and the detection averaged over all 21 faults. With ``--readme`` the text
between the ``<!-- tables:tep -->`` markers is replaced. Prints "skipped" without the data.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
DATA = ROOT / ".." / "shared" / "data" / "tep"
#: the test sets shown (0: the normal one)
SHOWN = (0, 1, 4, 11)


def tep_document(folder: Path) -> dict:
    from click.testing import CliRunner

    from quadfdd.cli import main

    out = CliRunner().invoke(main, ["tep", str(folder), "--json"])
    if out.exit_code != 0:
        raise SystemExit(f"quadfdd tep failed: {out.output.strip()}")
    return json.loads(out.stdout)


def table(doc: dict) -> str:
    res = doc["results"]
    rows = {int(r["fault"]): r for r in res["faults"]}
    pct = lambda v: f"{100 * v:.1f} %"  # noqa: E731
    lines = ["| test set | T² detection | SPE detection | T² false alarms | SPE false alarms | largest SPE contribution |",
             "|---|---|---|---|---|---|"]
    for fault in SHOWN:
        r = rows[fault]
        lines.append(f"| {'normal (d00_te)' if fault == 0 else f'IDV({fault})'} | {pct(r['t2_detection'])} | "
                     f"{pct(r['spe_detection'])} | {pct(r['t2_false_alarm'])} | {pct(r['spe_false_alarm'])} | "
                     f"{r.get('top_spe_contribution') or '-'} |")
    faults = [r for f, r in rows.items() if f != 0]
    lines.append(f"| mean of the {len(faults)} faults | {pct(sum(r['t2_detection'] for r in faults) / len(faults))} | "
                 f"{pct(sum(r['spe_detection'] for r in faults) / len(faults))} | "
                 f"{pct(sum(r['t2_false_alarm'] for r in faults) / len(faults))} | "
                 f"{pct(sum(r['spe_false_alarm'] for r in faults) / len(faults))} | |")
    lines += ["", f"`quadfdd tep ../shared/data/tep --json` (`benchmarks/tep_table.py`): {res['n_components']} "
                  f"components, limits at {100 * res['alpha']:g} %: T² {res['t2_limit']:.2f} (new-observation F form), "
                  f"SPE {res['spe_limit']:.2f} (Jackson–Mudholkar). Detection after the onset (sample {res['onset']}), "
                  "false alarms before it; the contribution: the variable with the largest mean squared residual over "
                  "the samples whose SPE alarms after the onset."]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="?", type=Path, default=DATA)
    ap.add_argument("--readme", type=Path, default=None)
    args = ap.parse_args(argv)
    if not args.data.is_dir():
        print(f"skipped: {args.data} is absent (the shared data live in ../shared/data)")
        return
    body = table(tep_document(args.data))
    print(body)
    if args.readme:
        from readme_tables import replace_sections

        replace_sections(args.readme, {"tep": body})


if __name__ == "__main__":
    main()
