"""The per-minute calibration's choice, measured: a Gumbel tail of the held-out blocks' peaks against the
AR model of the held-out statistic (`quadfdd.fdd.budget.peak_limits.ar_calibrate`, the one kept).

For each training set of the shared ArduPilot hover flights and each block length (3, 5, 10 s), the
same held-out series (every block scored by monitors fitted without it) give the fast rule's limit
scale both ways, and the 25 mm cut's verdict with each. A method worth keeping gives limits that move
little with the block length and never below the plain 99 % limits.

    PYTHONPATH=src python3 benchmarks/flight_calibration.py [--readme README.md]

``--stability`` measures instead how far the random draws of the calibration (the AR simulation and its
bootstrap) move the limits and the verdicts: every training subset of the shared healthy flights
(`flight_subsets.training_subsets`) calibrated with `SEEDS` different draws, the fast and slow limits'
spread over them and every ArduPilot log's verdict under each, beside the same spread with the earlier
setting (`EARLIER`: 20 replicates of 100 simulated minutes, the 90 % quantile counted among them)::

    PYTHONPATH=src python3 benchmarks/flight_calibration.py --stability [--readme README.md]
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


#: random draws per training subset (`--stability`)
SEEDS = 10
#: the calibration's earlier setting: replicates, simulated minutes per replicate, the quantile counted
EARLIER = {"N_BOOT": 20, "BOOT_MINUTES": 100}


def fit_seeded(logs, offset: int):
    """A model whose calibration draws from seeds shifted by `offset` (every rule's own seed + 1000 offset)."""
    real = calibrator.ar_calibrate

    def seeded(*args, seed=0, **kw):
        return real(*args, seed=seed + 1000 * offset, **kw)

    calibrator.ar_calibrate = seeded
    try:
        return FlightFDD().fit(logs)
    finally:
        calibrator.ar_calibrate = real


def _earlier(on: bool, saved: dict):
    """Switch `peak_limits` to the `EARLIER` setting (the counted quantile) or back."""
    import numpy as np

    if on:
        saved.update({k: getattr(calibration, k) for k in (*EARLIER, "replicate_quantile")})
        for k, v in EARLIER.items():
            setattr(calibration, k, v)
        calibration.replicate_quantile = lambda reps, q: float(np.quantile(reps, q))
    else:
        for k, v in saved.items():
            setattr(calibration, k, v)


def _spread(values) -> tuple[float, float, float]:
    """(median, max / min, coefficient of variation) of positive values."""
    import numpy as np

    v = np.asarray(values, dtype=float)
    return float(np.median(v)), float(v.max() / v.min()), float(v.std(ddof=1) / v.mean())


def stability() -> str:
    """The `--stability` table and its summary (module docstring)."""
    import os
    import time

    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import flight_subsets as fs

    logs = fs.load_logs()
    lines = ["| trained on | fast limit: median (max / min over draws) | slow limit: median (max / min) | "
             "earlier setting: fast, slow max / min | verdicts that changed with the draw |", "|---|---|---|---|---|"]
    cv_now, cv_then, ratio_now, ratio_then, changed, pairs = [], [], [], [], [], 0
    t0 = time.perf_counter()
    for _, subset in fs.training_subsets(list(logs)):
        train = [logs[n] for n in subset]
        scales, verdicts = [], {}
        for k in range(SEEDS):
            model = fit_seeded(train, k)
            r = model.fdd_.calibration_["rules"]
            scales.append((r["fast"]["scale"], r["slow"]["scale"]))
            for name, log in logs.items():
                s = model.diagnose(log)
                verdicts.setdefault(name, set()).add((s.status, tuple(s.components)))
        saved: dict = {}
        _earlier(True, saved)
        try:
            before = [(lambda r: (r["fast"]["scale"], r["slow"]["scale"]))(fit_seeded(train, k).fdd_.calibration_["rules"])
                      for k in range(SEEDS)]
        finally:
            _earlier(False, saved)
        now = [_spread(col) for col in zip(*scales)]
        then = [_spread(col) for col in zip(*before)]
        cv_now += [c for _, _, c in now]
        cv_then += [c for _, _, c in then]
        ratio_now += [q for _, q, _ in now]
        ratio_then += [q for _, q, _ in then]
        moved = [f"{Path(n).stem}: " + " / ".join(sorted(f"{st}{' ' + ','.join(map(str, c)) if c else ''}"
                                                       for st, c in v)) for n, v in verdicts.items() if len(v) > 1]
        changed += moved
        pairs += len(verdicts)
        lines.append(f"| {fs.label(subset)} | {now[0][0]:.1f} ({now[0][1]:.2f}) | {now[1][0]:.2f} ({now[1][1]:.2f}) | "
                     f"{then[0][1]:.2f}, {then[1][1]:.2f} | {'; '.join(moved) or 'none'} |")
    lines += ["", f"Over {len(ratio_now) // 2} training subsets and {SEEDS} draws each: the fast and slow limits' "
              f"coefficient of variation over the draws is {100 * np.mean(cv_now):.0f} % on average (the earlier "
              f"setting {100 * np.mean(cv_then):.0f} %), their largest max / min {max(ratio_now):.2f} "
              f"(earlier {max(ratio_then):.2f}); {len(changed)} of {pairs} verdicts (a log scored by a subset's "
              f"model) changed with the draw. Each motor's own limit (the motor rule) has no random draw. "
              f"({time.perf_counter() - t0:.0f} s at load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)"]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--readme", type=Path, default=None)
    ap.add_argument("--stability", action="store_true", help="the limits' and verdicts' spread over random draws")
    args = ap.parse_args(argv)
    if not CUT.is_dir():
        print(f"skipped: {CUT} is absent (the shared data live in ../shared/data)")
        return
    if args.stability:
        table = stability()
        if args.readme is not None:
            from readme_tables import replace_sections

            replace_sections(args.readme, {"calibration_stability": table})
        print(table)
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
