"""What the scorer's plausibility check costs: the shared logs scored with and without it, one sample at a
time (the live path, its worst case) and at once, in the same run.

    PYTHONPATH=src python3 benchmarks/plausibility.py [--repeats 3]

For each shared log (each trained on its first healthy flight as `tests/test_one_scorer.py` does): the
median time of `FlightScorer.update` over the whole frame at once and over its rows one by one, with the
check and with it replaced by one that finds nothing, and their ratio; the load average beside them
(the machine may be shared). Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"
CASES = [("ardupilot_cutprop/hover_25mm_cut_1.BIN", "ardupilot_cutprop/hover_good_prop_1.BIN"),
         ("rflymad/TestCase_3_2000000002.ulg", "rflymad/TestCase_1_2000000000.ulg")]


def _time(model, frame, one_by_one: bool) -> float:
    scorer = model.scorer()
    cols = {c: frame[c].to_numpy() for c in frame.columns}
    start = time.perf_counter()
    if one_by_one:
        for i in range(len(frame)):
            scorer.update({c: v[i:i + 1] for c, v in cols.items()})
    else:
        scorer.update(cols)
    scorer.close()
    return time.perf_counter() - start


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    from quadfdd.flight.model import FlightFDD
    from quadfdd.flight.scoring import plausibility
    from quadfdd.logs.read import read_log

    real = plausibility.SignalCheck.update
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print("log | samples | at once: with / without (s) | ratio | one by one: with / without (s) | ratio")
    for name, train in CASES:
        if not (DATA / name).is_file():
            print(f"{name}: absent", file=sys.stderr)
            continue
        model = FlightFDD().fit([read_log(DATA / train).before_onset(1.0) if "rflymad" in train
                                 else read_log(DATA / train)])
        frame = read_log(DATA / name, rate_hz=model.rate_hz_).frame
        row = []
        for one_by_one in (False, True):
            times = {}
            for label, update in (("with", real), ("without", lambda self, *a, **k: [])):
                plausibility.SignalCheck.update = update
                times[label] = statistics.median(_time(model, frame, one_by_one) for _ in range(args.repeats))
            plausibility.SignalCheck.update = real
            row.append(f"{times['with']:.3f} / {times['without']:.3f} | {times['with'] / times['without']:.2f}")
        print(f"{Path(name).name} | {len(frame)} | " + " | ".join(row))
    print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
