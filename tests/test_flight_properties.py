"""Properties of the flight verdicts on the shared logs that hold whatever the tuning: no
tuned outcome is locked here. Skipped when ../shared/data is absent.

Each log is scored by a model trained on the other healthy flight of its vehicle and manoeuvre, as
`benchmarks/flight_data.py` assigns it (the benchmarks publish the same runs).
"""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import pytest

from shared_data import DATA

pytest.importorskip("pyulog")
pytest.importorskip("pymavlink")
if not (DATA / "rflymad").is_dir() or not (DATA / "ardupilot_cutprop").is_dir():
    pytest.skip("../shared/data is absent", allow_module_level=True)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import flight_data as fd  # noqa: E402

BLOCKS_S = (3.0, 5.0, 10.0)


class Runs:
    """Each (case, options) fitted and scored once per module."""

    def __init__(self):
        self.cache = fd.LogCache()
        self.cases = fd.all_cases(self.cache)
        self.healthy = fd.healthy_cases(self.cache)
        self._done = {}

    def run(self, case, **options):
        key = (case.name, case.trained_on, tuple(id(t) for t in case.train), tuple(sorted(options.items())))
        if key not in self._done:
            self._done[key] = case.diagnose(**options)
        return self._done[key]

    def models(self):
        return [m for m, _ in self._done.values()]


@pytest.fixture(scope="module")
def runs():
    return Runs()


def test_a_healthy_flight_held_out_says_no_fault(runs):
    wrong = []
    for case in runs.healthy:
        model, s = runs.run(case)
        calibrated = model.fdd_.calibration_.get("status") == "calibrated"
        if s.status == "fault" or (calibrated and s.status != "no fault"):  # uncalibrated: inconclusive is right
            wrong.append(f"{case.name}: {s.status} {s.components} ({s.reason})")
    assert len(runs.healthy) >= 10 and not wrong, wrong


def test_a_hover_model_never_says_fault_on_a_healthy_straight_line_flight(runs):
    """Outside what it was trained on the model may say inconclusive, never fault."""
    hover = [runs.cache.read(p) for p in sorted(fd.CUT.glob("hover_good_prop_*.BIN"))]
    wrong = []
    for path in sorted(fd.CUT.glob("straight_good_prop_*.BIN")):
        case = fd.Case(path.name, "hover on straight", runs.cache.read(path), hover, trained_on="hover")
        s = runs.run(case)[1]
        if s.status == "fault":
            wrong.append(f"{path.name}: fault {s.components}")
    assert len(hover) == 2 and not wrong, wrong


@pytest.mark.slow  # long end to end: run by CI (python -m pytest -m slow)
def test_a_labelled_onset_is_detected_after_it(runs):
    labelled = [c for c in runs.cases if c.onset_s is not None]
    missed = []
    for case in labelled:
        s = runs.run(case)[1]
        if fd.outcome(case, s) != "found":
            missed.append(f"{case.name}: {s.status}, first alarm {s.first_alarm_s}, onset {case.onset_s:.3f}")
    assert len(labelled) == 6 and not missed, missed


def test_motor_1_is_among_the_named_for_the_documented_motor_1_faults(runs):
    motor1 = [c for c in runs.cases if c.motors == fd.MOTOR_1]
    wrong = []
    for case in motor1:
        s = runs.run(case)[1]
        if s.status != "fault" or 1 not in s.components:
            wrong.append(f"{case.name}: {s.status} {s.components}")
    assert len(motor1) == 8 and not wrong, wrong


def _growing(runs):
    """(smaller case, larger case) pairs: the same held-out log, the healthy training flight of the one a
    strict subset of the other's (any non-empty subset of the vehicle's healthy flights, then all)."""
    pairs = []
    for group in {c.group for c in runs.cases if c.train}:
        for case in [c for c in runs.cases + runs.healthy if c.group == group and c.train]:
            pool = case.train
            subsets = [list(s) for k in range(1, len(pool) + 1) for s in itertools.combinations(pool, k)]
            for small, large in itertools.combinations(subsets, 2):
                if set(map(id, small)) < set(map(id, large)):
                    pairs.append((fd.Case(**{**case.__dict__, "train": small}),
                                  fd.Case(**{**case.__dict__, "train": large})))
    return pairs


def test_more_healthy_training_flight_never_turns_no_fault_into_fault_nor_loses_a_fault(runs):
    broken = []
    for small, large in _growing(runs):
        a, b = fd.outcome(small, runs.run(small)[1]), fd.outcome(large, runs.run(large)[1])
        if small.healthy and a == "no fault" and b == "false fault":
            broken.append(f"{small.name}: no fault with {len(small.train)} training flight(s), fault with "
                          f"{len(large.train)}")
        if small.faulty and a == "found" and b != "found":
            broken.append(f"{small.name}: found with {len(small.train)} training flight(s), {b} with "
                          f"{len(large.train)}")
    assert not broken, broken


@pytest.mark.slow  # long end to end: run by CI (python -m pytest -m slow)
def test_block_length_from_3_to_10_s_flips_no_verdict(runs):
    flips = []
    for case in runs.cases:
        verdicts = {b: runs.run(case, calibrator__block_s=b)[1].status for b in BLOCKS_S}
        if len(set(verdicts.values())) > 1:
            flips.append(f"{case.name}: {verdicts}")
    assert not flips, flips


def test_no_calibrated_limit_below_the_plain_99_percent_limit(runs):
    for case in runs.cases + runs.healthy:  # every model the module fits, at least these
        runs.run(case)
    low = []
    for model in runs.models():
        cal = model.fdd_.calibration_
        names = "+".join(p["source"] for p in model.trained_on_)
        for key in ("scale", "slow_limit"):
            if cal.get(key) is not None and cal[key] < 1.0:
                low.append(f"{names}: {key} {cal[key]:.2f}")
    assert not low, low


def test_the_25mm_cuts_say_fault_motor_1_alone_on_any_subset_of_the_healthy_flights(runs):
    wrong = []
    for case in [c for c in runs.cases if c.motors == fd.MOTOR_1 and c.onset_s is None]:
        for k in range(1, len(case.train) + 1):
            for subset in itertools.combinations(case.train, k):
                s = runs.run(fd.Case(**{**case.__dict__, "train": list(subset)}))[1]
                if s.status != "fault" or list(s.components) != [1]:
                    names = "+".join(t.meta["source"] for t in subset)
                    wrong.append(f"{case.name} trained on {names}: {s.status} {s.components}")
    assert not wrong, wrong
