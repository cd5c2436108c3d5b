"""The per-minute calibration's choice, measured: a Gumbel tail of the held-out blocks' peaks against the
AR model of the held-out statistic (`quadfdd.fdd.budget.peak_limits.ar_calibrate`, the one kept).

For each training set of the shared ArduPilot hover flights and each block length (3, 5, 10 s), the
same held-out series (every block scored by monitors fitted without it) give the fast rule's limit
scale both ways, and the 25 mm cut's verdict with each. A method worth keeping gives limits that move
little with the block length and never below the plain 99 % limits.

    PYTHONPATH=src python3 benchmarks/flight_calibration.py [--readme README.md]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from quadfdd.fdd import rules
from quadfdd.fdd.budget import calibrator
from quadfdd.fdd.budget import peak_limits as calibration
from quadfdd.flight.model import FlightFDD
from quadfdd.logs.read import read_log

CUT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "ardupilot_cutprop"
TRAININGS = (("hover_good_prop_1.BIN",), ("hover_good_prop_2.BIN",), ("hover_good_prop_1.BIN", "hover_good_prop_2.BIN"))


def fit_recording(logs, block_s):
    """A fitted model, and the held-out detection series its fast rule was calibrated on."""
    seen = []
    real = calibrator.ar_calibrate

    def recording(series, budget, dt, persistence, window=None, *args, **kw):
        if window is None and not seen:
            seen.append((list(series), budget, persistence))
        return real(series, budget, dt, persistence, window, *args, **kw)

    calibrator.ar_calibrate = recording
    try:
        model = FlightFDD().set_params(calibrator__block_s=block_s).fit(logs)
    finally:
        calibrator.ar_calibrate = real
    return model, seen[0] if seen else None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--readme", type=Path, default=None)
    args = ap.parse_args(argv)
    if not CUT.is_dir():
        print(f"skipped: {CUT} is absent (the shared data live in ../shared/data)")
        return
    logs = {n: read_log(CUT / n) for n in ("hover_good_prop_1.BIN", "hover_good_prop_2.BIN", "hover_25mm_cut_1.BIN")}
    lines = ["| trained on | block (s) | blocks | Gumbel fast scale | AR fast scale (point, used) | 25 mm cut, AR |",
             "|---|---|---|---|---|---|"]
    for train in TRAININGS:
        for block_s in (3.0, 5.0, 10.0):
            model, rec = fit_recording([logs[n] for n in train], block_s)
            cut = model.diagnose(logs["hover_25mm_cut_1.BIN"])
            if rec is None:
                lines.append(f"| {' + '.join(train)} | {block_s:g} | - | - | - | {cut.status} |")
                continue
            series, budget, k = rec
            peaks = [rules.persistent_peak(r, k) for r in series]
            gumbel = calibration.calibrate(peaks, budget, "minute", block_s / 60.0)
            g = "-" if gumbel["scale"] is None else f"{gumbel['scale_point']:.2f}"
            fast = model.fdd_.calibration_["rules"]["fast"]
            named = f" {','.join(map(str, cut.components))}" if cut.status == "fault" else ""
            lines.append(f"| {' + '.join(t.replace('.BIN', '') for t in train)} | {block_s:g} | {len(series)} | {g} | "
                         f"{fast['scale_point']:.2f}, {fast['scale']:.2f} | {cut.status}{named} |")
    lines.append("\nGumbel: the (1 - p) quantile of a Gumbel law fitted to the log of the blocks' persistent peaks "
          "(p the rule's share of the budget per block), before the floor at 1; AR: the point estimate and the "
          "limit used (the bootstrap's 90 % quantile, at least the held-out maximum and 1).")
    table = "\n".join(lines)
    if args.readme is not None:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from readme_tables import replace_sections

        replace_sections(args.readme, {"calibration_choice": table})
    else:
        print(table)


if __name__ == "__main__":
    main()
