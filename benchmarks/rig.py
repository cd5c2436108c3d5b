"""Identify and validate the models on the measured Quanser rig; print the README's markdown tables.

    PYTHONPATH=src python benchmarks/rig.py [../shared/data/quanser_hover] [--readme README.md]

The `measured` preset (quadfdd.vehicle.params.quanser_hover_measured) holds the numbers printed
under "measured preset".
"""

from __future__ import annotations

import sys
from pathlib import Path

from quadfdd.logs.quanser import read_quanser_hover
from quadfdd.rig.study import markdown, run_study, summarize

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", nargs="?", type=Path, default=ROOT / ".." / "shared" / "data" / "quanser_hover")
    ap.add_argument("--readme", type=Path, default=None, help="Write the tables between its rig markers.")
    args = ap.parse_args(argv)
    frame = read_quanser_hover(args.folder)
    study = run_study(frame)
    summary = summarize(study)
    print(markdown(summary))
    if args.readme:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from readme_tables import replace_sections

        replace_sections(args.readme, {"rig": markdown(summary).strip()})
    p = study["params"]["measured"]
    print(f"\nmeasured preset: kf={p.kf:.5g} kq={p.kq:.5g} tau_m={p.tau_m:.5g} v_base={p.v_base:.5g} "
          f"inertia={tuple(round(j, 6) for j in p.airframe.inertia)} "
          f"restoring_stiffness={tuple(round(k, 5) for k in p.restoring_stiffness)} "
          f"restoring_offset={tuple(round(c, 6) for c in p.restoring_offset)}")
    print(f"rig match: {summary['rig_match']}")
    for note in summary["notes"]:
        print(f"- {note}")


if __name__ == "__main__":
    main()
