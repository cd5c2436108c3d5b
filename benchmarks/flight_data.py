"""What the flight benchmarks share: the shared logs read once, which healthy flight trains the model
that scores each log, the FlightFDD options a sweep may set, and a Poisson interval.

Which flight trains which model (every benchmark and `tests/test_flight_properties.py` use the same):

- ArduPilot (`../shared/data/ardupilot_cutprop`), per manoeuvre (``hover_*``, ``straight_*``): a healthy
  flight (``*_good_prop_*``) is scored by a model trained on the other healthy flights of its manoeuvre;
  a cut propeller by one trained on all of them.
- RflyMAD (`../shared/data/rflymad`), per kind (SITL ``_1000``, HIL ``_2000``, read at the kind's first
  log's rate): each log by a model trained on the flight before the onset (`FlightLog.before_onset`,
  `PRE_ONSET_MARGIN_S`) of the other logs of its kind, as the README's "RflyMAD as one vehicle".
- The PX4 SITL sample: one flight, too short to cut into two analysable segments; it trains on its own
  first `PX4_TRAIN_S` s and the rest of its segment is scored (held out in time, not by flight).
"""

from __future__ import annotations

import contextlib
import importlib
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"
CUT = DATA / "ardupilot_cutprop"
RFLY = DATA / "rflymad"
PX4_SAMPLE = DATA / "px4" / "sample_px4_events.ulg"
sys.path.insert(0, str(ROOT / "src"))

#: flight kept out of training before a labelled onset (s)
PRE_ONSET_MARGIN_S = 1.0
#: seconds of the PX4 sample's segment it trains on
PX4_TRAIN_S = 4.0
#: the motor that carries the documented motor-1 faults (RflyMAD's label; the ArduPilot 25 mm cuts)
MOTOR_1 = (1,)


class LogCache:
    """`read_log` of each (path, rate) once per process."""

    def __init__(self):
        self._logs = {}

    def read(self, path, rate_hz=None):
        from quadfdd.logs.read import read_log

        key = (str(path), rate_hz)
        if key not in self._logs:
            self._logs[key] = read_log(path, **({} if rate_hz is None else {"rate_hz": rate_hz}))
        return self._logs[key]


@dataclass
class Case:
    """One log to score and the healthy flight its model trains on.

    Attributes
    ----------
    name : str
        The log's file name (with " (pre-onset)" or " (after 4 s)" where only part is scored).
    group : str
        Vehicle and manoeuvre or kind: "hover", "straight", "RflyMAD SITL", "RflyMAD HIL", "PX4 SITL".
    log : FlightLog
        What is scored.
    train : list of FlightLog
        What the model is fitted on (empty: the log's own first `train_seconds`).
    healthy : bool
        Whether the whole scored flight is healthy.
    onset_s : float or None
        Labelled onset (the flight before it is healthy).
    motors : tuple of int or None
        The motor(s) of the fault when documented.
    train_seconds : float or None
        Train on the log's own first seconds (the PX4 sample) instead of `train`.
    trained_on : str
    """

    name: str
    group: str
    log: object
    train: list = field(default_factory=list)
    healthy: bool = True
    onset_s: float | None = None
    motors: tuple | None = None
    train_seconds: float | None = None
    trained_on: str = ""

    @property
    def faulty(self) -> bool:
        return not self.healthy

    def diagnose(self, **options):
        """Fit ``FlightFDD().set_params(**options)`` as the case says and diagnose its log: (model, LogScore)."""
        from quadfdd.flight.model import FlightFDD

        if self.train_seconds is not None:
            model = FlightFDD(train_seconds=self.train_seconds).set_params(**options).fit([self.log])
            start = model.trained_on_[0]["segment"]["start_s"] + self.train_seconds
            return model, model.diagnose(self.log, start=start, train=self.trained_on)
        model = FlightFDD().set_params(**options).fit(self.train)
        return model, model.diagnose(self.log, train=self.trained_on)


def _ardupilot(cache: LogCache, manoeuvre: str, healthy_only: bool) -> list[Case]:
    paths = sorted(CUT.glob(f"{manoeuvre}_*.BIN")) if CUT.is_dir() else []
    good = [p for p in paths if "good_prop" in p.name]
    cases = []
    for p in paths:
        healthy = p in good
        if healthy_only and not healthy:
            continue
        train = [q for q in good if q != p]
        if not train:
            continue
        cases.append(Case(p.name, manoeuvre, cache.read(p), [cache.read(q) for q in train], healthy=healthy,
                          motors=MOTOR_1 if "25mm" in p.name else None,
                          trained_on=" + ".join(q.stem for q in train)))
    return cases


def rflymad_kinds() -> dict[str, list[Path]]:
    paths = sorted(RFLY.glob("*.ulg")) if RFLY.is_dir() else []
    return {"RflyMAD SITL": [p for p in paths if "_1000" in p.name],
            "RflyMAD HIL": [p for p in paths if "_2000" in p.name]}


def _rflymad(cache: LogCache, pre_onset_only: bool) -> list[Case]:
    cases = []
    for kind, paths in rflymad_kinds().items():
        if len(paths) < 2:
            continue
        rate = cache.read(paths[0]).meta["rate_hz"]
        logs = {p.name: cache.read(p, rate) for p in paths}
        for name, log in logs.items():
            train = [o.before_onset(PRE_ONSET_MARGIN_S) for n, o in logs.items() if n != name]
            how = f"the other {kind} logs' flight before their onset"
            if pre_onset_only:
                cases.append(Case(f"{name} (pre-onset)", kind, log.before_onset(PRE_ONSET_MARGIN_S), train,
                                  trained_on=how))
            else:
                cases.append(Case(name, kind, log, train, healthy=False, onset_s=log.meta["fault_onset"],
                                  motors=MOTOR_1, trained_on=how))
    return cases


def _px4(cache: LogCache) -> list[Case]:
    if not PX4_SAMPLE.is_file():
        return []
    return [Case(f"{PX4_SAMPLE.name} (after {PX4_TRAIN_S:g} s)", "PX4 SITL", cache.read(PX4_SAMPLE),
                 train_seconds=PX4_TRAIN_S, trained_on=f"its own first {PX4_TRAIN_S:g} s")]


def healthy_cases(cache: LogCache) -> list[Case]:
    """Every held-out healthy flight: ArduPilot good propellers, RflyMAD before its onset, the PX4 sample."""
    return (_ardupilot(cache, "hover", True) + _ardupilot(cache, "straight", True) + _rflymad(cache, True)
            + _px4(cache))


def all_cases(cache: LogCache) -> list[Case]:
    """Every shared log that can be scored, each with the model the module docstring gives it."""
    return (_ardupilot(cache, "hover", False) + _ardupilot(cache, "straight", False) + _rflymad(cache, False)
            + _px4(cache))


# ---------------------------------------------------------------------------------- options
#: a default that is still a module constant where it is not (yet) a FlightFDD option: module, name
CONSTANT_FALLBACK = {"envelope_margin": ("quadfdd.flight.model", "LANDING_DROP"),
                     "min_r2": ("quadfdd.model.effectiveness", "MIN_R2"),
                     "level_prior_df": ("quadfdd.fdd.motor_evidence", "LEVEL_PRIOR_DF")}


def flight_params() -> dict:
    from quadfdd.flight.model import FlightFDD

    return FlightFDD().get_params()


def how_settable(name: str) -> str | None:
    """"option" (a FlightFDD parameter), "constant" (a module constant, monkeypatched) or None (neither)."""
    if name in flight_params():
        return "option"
    if name in CONSTANT_FALLBACK:
        module, attr = CONSTANT_FALLBACK[name]
        if hasattr(importlib.import_module(module), attr):
            return "constant"
    return None


def current_default(name: str):
    how = how_settable(name)
    if how == "option":
        return flight_params()[name]
    if how == "constant":
        module, attr = CONSTANT_FALLBACK[name]
        return getattr(importlib.import_module(module), attr)
    return None


@contextlib.contextmanager
def setting(name: str, value):
    """Within the block, `name` = `value`: yields the FlightFDD options to pass (a constant is patched)."""
    how = how_settable(name)
    if how == "option":
        yield {name: value}
        return
    if how is None:
        raise KeyError(name)
    module, attr = CONSTANT_FALLBACK[name]
    mod = importlib.import_module(module)
    old = getattr(mod, attr)
    setattr(mod, attr, value)
    try:
        yield {}
    finally:
        setattr(mod, attr, old)


def setting_label(name: str) -> str:
    how = how_settable(name)
    if how == "constant":
        module, attr = CONSTANT_FALLBACK[name]
        return f"{name} (not yet an option: the module constant {module}.{attr}, monkeypatched)"
    return name


# ---------------------------------------------------------------------------------- outcomes
#: a first alarm this long before a labelled onset is a false one (the scorer's label-timing allowance)
EARLY_ALARM_S = 0.5


def outcome(case: Case, score) -> str:
    """What a pilot reads from the verdict on `case`: "false fault" (``fault`` on a healthy log, or its
    first alarm more than `EARLY_ALARM_S` before a labelled onset), "found" (``fault`` on a faulty log),
    "missed" (a faulty log not ``fault``), "no fault", "inconclusive" or "not scored" (healthy logs)."""
    if score is None:
        return "not scored" if case.healthy else "missed"
    if score.status != "fault":
        return "missed" if case.faulty else score.status
    if case.healthy:
        return "false fault"
    if case.onset_s is not None and (score.first_alarm_s is None
                                     or score.first_alarm_s < case.onset_s - EARLY_ALARM_S):
        return "false fault"
    return "found"


# ---------------------------------------------------------------------------------- statistics
def poisson_interval(k: int, exposure: float, level: float = 0.95) -> tuple[float, float]:
    """Exact (Garwood) interval of a Poisson rate: `k` events over `exposure` (e.g. minutes)."""
    from scipy import stats

    if exposure <= 0:
        return (float("nan"), float("nan"))
    a = (1 - level) / 2
    lo = 0.0 if k == 0 else stats.chi2.ppf(a, 2 * k) / 2
    hi = stats.chi2.ppf(1 - a, 2 * k + 2) / 2
    return (float(lo / exposure), float(hi / exposure))


def alarm_count(score) -> int:
    """Persistent alarm episodes of a `LogScore` (its alarms per flight-minute times its scored minutes);
    without that field, 1 when the verdict alarmed at all (a lower bound)."""
    rate = getattr(score, "alarms_per_minute", None)
    if rate is None:
        return int(score.first_alarm_s is not None)
    return int(round(rate * scored_minutes(score)))


def scored_minutes(score) -> float:
    return max(score.scored_to_s - score.scored_from_s, 0.0) / 60.0


def motors(score) -> str:
    return ",".join(str(c) for c in score.components) or "-"
