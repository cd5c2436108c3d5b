"""What each remaining speed trick buys: the same work with the trick and without it, interleaved.

    PYTHONPATH=src python3 benchmarks/speed_tricks.py [--rounds 3] [--only NAME]

A trick stays only where it pays at least 20 % of its command's time and lives in one module
(`docs/performance.md` § Speed tricks). Each comparison runs the same work with the trick and with it switched off (the code it
replaced put back by a patch in this process), alternating, `--rounds` times, and prints both ranges
and the ratio of the medians (the machine is shared: compare within a round, not across runs):

- ``transforms``: `model.secondary` keeps the last transforms keyed by a digest of the fitted state
  and the frame; `evaluate` diagnoses each dataset with seven methods whose secondary variables are
  fitted alike. Work: `evaluate`'s defaults for one seed, serially.
- ``evaluation-worker``: `app.reproduce` runs its small evaluation in one worker process beside its own
  fits and charts. Work: `reproduce` (report included); without the trick the evaluation runs in the
  process after the fits.
- ``core-scratch``: the compiled core's scratch a finished flight leaves to its model's next flight
  (`CoreLayout.release`), whose pages the system has mapped already. Work: `diagnose(use_core=True)` of the
  three 222 Hz RflyMAD HIL logs, 40 times each, with models loaded from their files (fitted in a process of
  their own, `diagnose_speed.FIT`), as a fleet scored with a saved model; measured first, before the other
  tricks' work fills the allocator. Without the trick each flight allocates its own (skipped without
  ../shared/data).
Prints, asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time


def transforms(on: bool) -> None:
    from quadfdd.model import secondary
    from quadfdd.runs.montecarlo import evaluate

    cached = secondary.SecondaryVariables.transform
    secondary._TRANSFORMS.clear()
    if not on:
        secondary.SecondaryVariables.transform = lambda self, frame: self._secondary(frame, compute=True)[0]
    try:
        evaluate(seeds=[0], executor="serial")
    finally:
        secondary.SecondaryVariables.transform = cached
        secondary._TRANSFORMS.clear()


def evaluation_worker(on: bool) -> None:
    from concurrent.futures import Future

    from quadfdd.app import reproduce as app
    from quadfdd.runs.montecarlo import quick_evaluation

    background = app._in_background

    def afterwards(seed):  # the evaluation in this process, when the report asks for it
        class Later(Future):
            def result(self, timeout=None):
                if not self.done():
                    self.set_result(quick_evaluation(seed=seed, executor="serial"))
                return super().result(timeout)
        return Later()

    app._in_background = background if on else afterwards
    try:
        app.reproduce(tempfile.mkdtemp(prefix="quadfdd-trick-"))
    finally:
        app._in_background = background


_FLEET: dict = {}


def core_scratch(on: bool) -> None:
    import subprocess
    import sys
    from pathlib import Path

    from quadfdd.flight.model import FlightFDD
    from quadfdd.flight.scoring import core_layout
    from quadfdd.logs.read import read_log

    if not _FLEET:
        from diagnose_speed import FIT

        hil = sorted(str(p) for p in (Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "rflymad").glob(
            "TestCase_*_2*.ulg"))
        if len(hil) < 3:
            print("core-scratch: ../shared/data is absent, skipped")
            _FLEET["none"] = None
            return
        saved = Path(tempfile.mkdtemp(prefix="quadfdd-trick-"))
        subprocess.run([sys.executable, "-c", FIT, str(saved), *hil], check=True)
        rate = read_log(hil[0]).meta["rate_hz"]
        _FLEET.update({Path(p).name: (FlightFDD.load(saved / (Path(p).name + ".zip")), read_log(p, rate_hz=rate))
                       for p in hil})
    if "none" in _FLEET:
        return
    kept = core_layout.CoreLayout.release

    def dropped(layout):  # the flight's scratch dropped with it: the next flight allocates its own
        layout._buf, layout._size, layout._views = None, 0, {}

    core_layout.CoreLayout.release = kept if on else dropped
    try:
        for _ in range(40):
            for model, log in _FLEET.values():
                model.diagnose(log, use_core=True)
    finally:
        core_layout.CoreLayout.release = kept


TRICKS = {"core-scratch": core_scratch, "transforms": transforms, "evaluation-worker": evaluation_worker}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--only", choices=sorted(TRICKS), default=None)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} at the start")
    saved = []
    for name, work in TRICKS.items():
        if args.only and name != args.only:
            continue
        work(True)  # warm: imports, compiled kernels, the first fits
        times = {True: [], False: []}
        for _ in range(args.rounds):
            for on in (True, False):
                t0 = time.perf_counter()
                work(on)
                times[on].append(time.perf_counter() - t0)
        with_, without = statistics.median(times[True]), statistics.median(times[False])
        print(f"{name}: with {min(times[True]):.1f}-{max(times[True]):.1f} s, without "
              f"{min(times[False]):.1f}-{max(times[False]):.1f} s; without / with = {without / with_:.2f} "
              f"(the trick saves {100 * (1 - with_ / without):.0f} % of the time without it); load average "
              f"{os.getloadavg()[0]:.1f}")
        share = 1 - with_ / without
        saved.append(f"{name} {'saves' if share >= 0 else 'costs'} {100 * abs(share):.0f} % ({with_:.1f} s with it, "
                     f"{without:.1f} s without, median of {args.rounds} round(s); pays: "
                     f"{'yes' if share >= 0.2 else 'no'})")
    print(f"summary: {'; '.join(saved)} (a trick stays where it saves at least 20 %)")


if __name__ == "__main__":
    main()
