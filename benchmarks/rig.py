"""Identify and validate the models on the measured Quanser rig; print the README's markdown tables.

    PYTHONPATH=src python benchmarks/rig.py [../shared/data/quanser_hover]

The `measured` preset (quadfdd.plant.params.quanser_hover_measured) holds the numbers printed
under "measured preset".
"""

from __future__ import annotations

import sys
from pathlib import Path

from quadfdd.io.quanser import read_quanser_hover
from quadfdd.rig.study import markdown, run_study, summarize

ROOT = Path(__file__).resolve().parents[1]


def main(folder=None):
    folder = Path(folder) if folder else ROOT / ".." / "shared" / "data" / "quanser_hover"
    frame = read_quanser_hover(folder)
    study = run_study(frame)
    summary = summarize(study)
    print(markdown(summary))
    p = study["params"]["measured"]
    print(f"\nmeasured preset: kf={p.kf:.5g} kq={p.kq:.5g} tau_m={p.tau_m:.5g} v_base={p.v_base:.5g} "
          f"inertia={tuple(round(j, 6) for j in p.airframe.inertia)}")
    for note in summary["notes"]:
        print(f"- {note}")


if __name__ == "__main__":
    main(*sys.argv[1:])
