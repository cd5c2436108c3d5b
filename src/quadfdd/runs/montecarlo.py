"""`quadfdd evaluate`: Monte-Carlo evaluation of the pipeline and two baselines beyond the paper.

Work units are (seed, fault class, severity). Every unit simulates its own test runs with a seed
derived from that triple by `numpy.random.SeedSequence` (never from global state or from which other
units exist), and diagnoses them with every method, each fitted on the same healthy training runs of
that seed (their own derived seed, so training runs are never test runs). A unit's result depends on
the unit alone, so serial, local-process and Dask execution give identical numbers.

Severity is a multiple of each fault class's default size (paper Table 6 for A and B): A 30 %/20 %
blade loss, B gain 0.8, ``rotor:I`` 30 % loss, ``motor:I`` gain 0.8, ``sensor:CH`` 0.5° bias. So 0.5
halves the fault, 1.5 makes it 1.5 times larger. Runs are simulated at the 500 Hz control rate and
decimated by 10 to 50 Hz after the secondary variables are computed, as in `quadfdd reproduce`.

Metrics (per method × fault class × severity; `quadfdd.runs.metrics.group_rates`):
detection rate (share of runs alarmed), mean detection delay (samples at 50 Hz from the onset; for the
settled variant, from the first settled sample), channel / component-type / component isolation
accuracy (shares of all runs, undetected runs count as wrong), and on held-out healthy runs the
run-level false-alarm rate and the sample-level alarm rate of the detection statistic. A metric a
method cannot answer is None (N/A).
"""

from __future__ import annotations

import functools
import os
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd

from quadfdd.core.display import Display
from quadfdd.core.errors import QuadfddError, UsageError
from quadfdd.data.dataset import runs_of
from quadfdd.parallel import die_with_parent, map_units
from quadfdd.runs.methods import DEFAULT_METHODS, METHOD_NOTES, METHODS, MODES, make_method  # noqa: F401
from quadfdd.runs.metrics import (
    group_rates,
    labels_of,
    physical_channels,
    run_record,
    sample_alarm_rate,
    truth_of,
)

FAULT_CLASSES = ("A", "B", "rotor:1", "rotor:2", "rotor:3", "rotor:4", "motor:1", "motor:2", "motor:3",
                 "motor:4", "sensor:phi")
#: default size of each fault kind (the `fault_preset` severity at multiple 1)
DEFAULT_SIZE = {"A": 0.3, "B": 0.2, "rotor": 0.3, "motor": 0.2, "sensor": 0.5}
SEVERITIES = (0.5, 1.0, 1.5)
#: the metrics each method can answer besides detection and false alarms
ANSWERS = {"prior-residual": ("channel",), "effectiveness": ("channel", "components")}
METRICS = ("detection_rate", "mean_delay_samples", "channel_accuracy", "channel_chance", "channel_acting_accuracy",
           "channel_acting_chance", "type_accuracy", "components_accuracy")
HEALTHY_METRICS = ("false_alarm_rate", "false_alarm_ci95", "sample_alarm_rate")
SIM = {"control_rate_hz": 500.0, "log_rate_hz": 50.0}
#: fixed root of every derived seed: results do not depend on global random state
ROOT_ENTROPY = 20160705


@dataclass(frozen=True)
class Unit:
    """One work unit: `runs` test runs of `fault` at `severity` (None for healthy) for `seed`."""

    seed: int
    fault: str
    severity: float | None
    runs: int
    samples: int = 155
    train_runs: int = 15
    methods: tuple = DEFAULT_METHODS
    false_alarm_rate: float | None = 0.01


def derived_seed(*key: int) -> int:
    """A 64-bit seed from a key of non-negative integers (SeedSequence spawn key)."""
    state = np.random.SeedSequence(ROOT_ENTROPY, spawn_key=tuple(int(k) for k in key)).generate_state(2, np.uint32)
    return int(state[0]) << 32 | int(state[1])


def training_seed(seed: int) -> int:
    return derived_seed(seed, 0)


def unit_seed(unit: Unit) -> int:
    sev = 0 if unit.severity is None else int(round(unit.severity * 1000))
    return derived_seed(unit.seed, 1, sev, *unit.fault.encode())


def _factor() -> int:
    return int(SIM["control_rate_hz"] / SIM["log_rate_hz"])


def _n_sim(samples: int) -> int:
    return (samples - 1) * _factor() + 1


def fault_size(fault: str, severity: float) -> float:
    """The `fault_preset` severity of `fault` at a multiple `severity` of its default size."""
    kind = fault if fault in DEFAULT_SIZE else fault.partition(":")[0]
    return DEFAULT_SIZE[kind] * severity


@functools.lru_cache(maxsize=4)
def fitted_methods(seed: int, train_runs: int, samples: int, methods: tuple,
                   false_alarm_rate=0.01) -> tuple[dict, np.ndarray]:
    """Every method fitted on the healthy training runs of `seed` (cached per worker process), and the
    training runs' healthy torque spread per axis (the unit of the physical channel truth)."""
    from quadfdd.plant.experiment import make_dataset
    from quadfdd.runs.metrics import healthy_torque_spread
    from quadfdd.vehicle.params import HoverParams

    train = make_dataset(train_runs, [], 0, samples=_n_sim(samples), seed=training_seed(seed),
                         log_rate=SIM["control_rate_hz"])
    spread = healthy_torque_spread(train, HoverParams())
    return {name: make_method(name, _factor(), false_alarm_rate).fit(train) for name in methods}, spread


def run_unit(unit: Unit) -> dict:
    """Simulate the unit's test runs, diagnose them with every method, return run records per method."""
    from quadfdd.plant.experiment import make_dataset
    from quadfdd.vehicle.params import HoverParams

    models, spread = fitted_methods(unit.seed, unit.train_runs, unit.samples, unit.methods, unit.false_alarm_rate)
    if unit.severity is None:
        test = make_dataset(unit.runs, [], 0, samples=_n_sim(unit.samples), seed=unit_seed(unit),
                            log_rate=SIM["control_rate_hz"])
    else:
        test = make_dataset(0, [unit.fault], unit.runs, samples=_n_sim(unit.samples), seed=unit_seed(unit),
                            severity=fault_size(unit.fault, unit.severity), log_rate=SIM["control_rate_hz"])
    labels = labels_of(test)
    airframe = HoverParams().airframe
    truths = {int(r): truth_of(labels[int(r)], airframe, physical_channels(run, spread)) for r, run in runs_of(test)}
    records = {}
    for name, model in models.items():
        records[name] = [_answerable(name, run_record(d, truths[d.run], sample_alarm_rate(d)))
                         for d in model.diagnose(test)]
    truth = dict(next(iter(truths.values())))
    if truth.get("faulty"):  # the class's truth: its most frequent physical channel set
        sets = [",".join(t["channels"]) for t in truths.values()]
        truth["channels"] = max(sorted(set(sets)), key=sets.count).split(",")
    return {"unit": asdict(unit), "truth": truth, "records": records}


def _answerable(method: str, rec: dict) -> dict:
    """Blank out (None) the verdicts a method cannot give, so its accuracies read N/A."""
    answers = ANSWERS.get(method)
    if answers is None:
        return rec
    for key, what in (("channel_ok", "channel"), ("type_ok", "type"), ("components_ok", "components")):
        if key in rec and what not in answers:
            rec[key] = None
    return rec


# --------------------------------------------------------------------------- execution
#: a local pool pays from this many units per seed: every worker repeats the seed's fit (13-29 s here
#: against 2-3.4 s per unit), measured by benchmarks/executor_choice.py on 2 shared cores:
#: pool/serial 1.96 at 2 units, 1.75 at 3, 0.62-0.90 at 5
MIN_POOL_UNITS_PER_SEED = 5


def choose_executor(n_units: int, n_seeds: int, workers: int, cpus: int | None = None) -> tuple[str, str]:
    """``("serial" | "processes", why)``: serial when the work is too small to pay for processes.

    With several seeds a pool gets one seed per task and fits it once; with one seed it splits that
    seed's units and every worker repeats the fit, so it pays only with enough units per seed
    (`MIN_POOL_UNITS_PER_SEED`). Always serial with one worker or one usable core.
    """
    from quadfdd.core.threads import usable_cores

    if cpus is None:
        cpus = usable_cores()
    per_seed = n_units / max(n_seeds, 1)
    if min(workers, cpus) < 2:
        return "serial", f"serial (1 worker or 1 usable core: {cpus} core(s), {workers} worker(s))"
    if n_seeds >= 2:
        return "processes", f"{min(workers, cpus)} local processes, one seed per task ({n_seeds} seeds)"
    if per_seed < MIN_POOL_UNITS_PER_SEED:
        return "serial", (f"serial ({per_seed:g} work unit(s) per seed, below the {MIN_POOL_UNITS_PER_SEED} that pay "
                          "for a process pool: every worker repeats each seed's fit)")
    return "processes", f"{min(workers, cpus)} local processes ({per_seed:g} work units per seed)"


def run_units(units, finished=None) -> list:
    """`run_unit` over units of one seed, in this process: the seed's methods are fitted once.

    `finished`, a queue, gets a 1 after each unit (so that a progress bar moves per unit, not per seed).
    """
    out = []
    for u in units:
        out.append(run_unit(u))
        if finished is not None:
            finished.put(1)
    return out


def _map(units, executor, workers: int, progress):
    """Run `run_unit` over `units`, results in unit order.

    On a pool or a cluster with several seeds, the work goes out one seed at a time, so each seed's
    methods are fitted once (`fitted_methods` is cached in the process that runs the seed) instead of
    once in every worker that gets one of its units. A unit's result depends on the unit alone, so
    the numbers are the same either way.
    """
    seeds = list(dict.fromkeys(u.seed for u in units))
    if executor == "serial" or len(seeds) < 2:
        return map_units(run_unit, units, executor, workers, progress)
    groups = [[u for u in units if u.seed == seed] for seed in seeds]
    if progress is not None and (executor is None or executor == "processes"):
        by_group = _map_counted(groups, workers, progress)
    else:  # a cluster: the bar moves per seed
        sizes = iter([len(g) for g in groups])
        tick = (lambda n: progress(next(sizes))) if progress is not None else None
        by_group = map_units(run_units, groups, executor, workers, tick)
    done = {}
    for group, results in zip(groups, by_group):
        done.update({id(u): r for u, r in zip(group, results)})
    return [done[id(u)] for u in units]


def _map_counted(groups, workers: int, progress) -> list:
    """`run_units` over the seeds' groups on a local pool, `progress(1)` after every unit.

    Each worker puts a 1 on a queue of a manager process after each unit; a thread of this process
    passes them on, so the bar moves per unit while this thread waits for the seeds' results (which
    end together, two seeds on two workers). The manager ignores Ctrl-C (this process stops the
    others when it is interrupted) and ends with this process however it ends (`_manager_setup`).
    """
    import functools
    import threading
    from multiprocessing.managers import SyncManager

    manager = SyncManager()
    manager.start(_manager_setup, (os.getpid(),))
    try:
        finished = manager.Queue()

        def relay():
            try:
                while finished.get() is not None:
                    progress(1)
            except (EOFError, OSError):  # the manager is gone: the run ended or was interrupted
                pass

        reader = threading.Thread(target=relay, name="quadfdd-progress", daemon=True)
        reader.start()
        results = map_units(functools.partial(run_units, finished=finished), groups, None, workers)
        finished.put(None)
        reader.join()
        return results
    finally:
        manager.shutdown()


def _manager_setup(parent: int) -> None:
    """The progress manager's start: Ctrl-C is its parent's to handle, and it ends with its parent
    (SIGTERM or SIGKILL of the command left it running, adopted by init, holding the terminal), also
    when the parent was killed while this process was starting."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent)


# ------------------------------------------------------------------------------ result
@dataclass(repr=False)
class EvaluationResult(Display):
    """Rates of every method on every fault class and severity.

    Attributes
    ----------
    settings : dict
        Seeds, severities, fault classes, methods, run counts.
    rows : list of dict
        One row per method × fault class × severity (severity None for healthy): n_runs and the
        metrics of `METRICS` (faults) or `HEALTHY_METRICS` (healthy).
    records : dict (method, fault, severity) -> list of dict
        The run records behind the rows.
    elapsed_s : float
    executor : str
        Where the units ran and why (e.g. "serial (3 work unit(s) per seed, below ...)").
    """

    settings: dict
    rows: list
    records: dict = field(repr=False, default_factory=dict)
    elapsed_s: float = 0.0
    executor: str = ""

    def to_frame(self, pooled: bool = False) -> pd.DataFrame:
        """The rows (or the rows pooled over severities) as a DataFrame."""
        return pd.DataFrame(self.pooled() if pooled else self.rows)

    def summary(self) -> dict:
        s = self.settings
        return {"methods": ", ".join(s["methods"]), "faults": len(s["faults"]), "seeds": s["n_seeds"],
                "rows": len(self.rows), "elapsed_s": self.elapsed_s, "executor": self.executor}

    def _html_frame(self):
        return pd.DataFrame(self.headline())

    def pooled(self) -> list[dict]:
        """One row per method × fault class, runs of every severity pooled."""
        # a report asks for them several times: computed once per set of records (each row a copy)
        key = (id(self.records), len(self.records))
        cached = self.__dict__.get("_pooled")
        if cached is None or cached[0] != key:
            groups: dict = {}
            for (method, fault, _sev), recs in self.records.items():
                groups.setdefault((method, fault), []).extend(recs)
            rows = [_row(m, f, None, recs, self._truth(f)) for (m, f), recs in groups.items()]
            cached = self.__dict__["_pooled"] = (key, [{k: v for k, v in r.items() if k != "severity"} for r in rows])
        return [dict(r) for r in cached[1]]

    def headline(self) -> list[dict]:
        """One row per method: mean over faulty classes (pooled) of each metric, and false alarms."""
        out = []
        pooled = self.pooled()
        for method in self.settings["methods"]:
            rows = [r for r in pooled if r["method"] == method]
            faulty = [r for r in rows if r["fault"] != "healthy"]
            head = {"method": method}
            for m in METRICS:
                vals = [r[m] for r in faulty if r.get(m) is not None]
                head[m] = float(np.mean(vals)) if vals else None
            healthy = next((r for r in rows if r["fault"] == "healthy"), {})
            head.update({m: healthy.get(m) for m in HEALTHY_METRICS})
            head["healthy_runs"] = healthy.get("n_runs")
            out.append(head)
        return out

    def _truth(self, fault):
        return self.settings["truths"][fault]

    def to_dict(self, runs: bool = False) -> dict:
        """A JSON-able dict: settings, method notes, and under ``results`` the headline, the pooled rows and
        the rows per severity (and the run records if `runs`), as `quadfdd.core.jsonutil.envelope` publishes it."""
        results = {"headline": self.headline(), "pooled": self.pooled(), "rows": self.rows}
        if runs:
            results["runs"] = [{"method": m, "fault": f, "severity": s, "runs": r}
                               for (m, f, s), r in self.records.items()]
        return {"settings": self.settings, "method_notes": {m: METHOD_NOTES[m] for m in self.settings["methods"]},
                "results": results, "elapsed_s": self.elapsed_s, "executor": self.executor}

    def plot(self, metrics=("detection_rate", "channel_accuracy", "type_accuracy", "components_accuracy")):
        """Grouped bars of the pooled rates per fault class, one bar per method; returns the figure."""
        from quadfdd.report.charts import rate_bars

        table: dict = {}
        for r in self.pooled():
            if r["fault"] != "healthy":
                table.setdefault(r["method"], {})[r["fault"]] = r
        return rate_bars(table, metrics, f"Monte-Carlo evaluation ({self.settings['n_seeds']} seeds, severities "
                                         f"{', '.join(map(str, self.settings['severities']))}, pooled)")


def _row(method, fault, severity, recs, truth) -> dict:
    rates = group_rates(recs, truth)
    row = {"method": method, "fault": fault, "severity": severity, "n_runs": rates["n_runs"]}
    row.update({m: rates[m] for m in (METRICS if truth.get("faulty") else HEALTHY_METRICS)})
    if truth.get("faulty"):
        row["true_channel"] = rates.get("true_channel")  # the physical truth's channels, with run counts
    return row


# --------------------------------------------------------------------------- the entry
def _seeds(seeds) -> list[int]:
    if isinstance(seeds, (int, np.integer)):
        if seeds < 1:
            raise UsageError(f"seeds must be >= 1, got {seeds}")
        return list(range(int(seeds)))
    out = [int(s) for s in seeds]
    if not out or min(out) < 0:
        raise UsageError(f"give at least one seed, all >= 0; got {list(seeds)}")
    return out


def _check(faults, severities, methods, runs, healthy_runs, samples):
    from quadfdd.plant.faults import effects_of, fault_preset

    if int(runs) != runs or runs < 1:
        raise UsageError(f"runs must be a whole number >= 1, got {runs}")
    if int(healthy_runs) != healthy_runs or healthy_runs < 1:
        raise UsageError(f"healthy runs must be a whole number >= 1, got {healthy_runs}")
    if samples < 20:
        raise UsageError(f"samples must be >= 20 (the settled variant skips 1 s = 50 samples; 155 is the "
                           f"paper's), got {samples}")
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise UsageError(f"unknown method(s) {', '.join(unknown) or '(none given)'}; choose from {', '.join(METHODS)}")
    if not severities or any(not s > 0 for s in severities):
        raise UsageError(f"severities are multiples of each fault's default size and must be > 0, got {list(severities)}")
    for f in faults:
        if f == "healthy":
            raise UsageError("healthy runs are always evaluated (held out); list only fault classes")
        kind = f if f in DEFAULT_SIZE else f.partition(":")[0]
        if kind not in DEFAULT_SIZE:
            try:
                fault_preset(f)  # raises the clear message for unknown names
            except QuadfddError as exc:
                raise UsageError(str(exc)) from None
            raise UsageError(f"fault class {f!r} has no default size; use one of {', '.join(FAULT_CLASSES)}")
        for s in severities:
            try:
                effects_of([fault_preset(f, severity=fault_size(f, s))], 4)
            except QuadfddError as exc:
                raise UsageError(f"fault {f} at severity {s} (x default): {exc}") from None


def evaluate(runs: int = 4, seeds=2, severities=SEVERITIES, faults=FAULT_CLASSES, methods=DEFAULT_METHODS,
             healthy_runs: int | None = None, train_runs: int = 15, samples: int = 155, executor=None,
             workers: int = 2, progress=None, false_alarm_rate: float | None = 0.01) -> EvaluationResult:
    """Monte-Carlo evaluation over seeds, fault classes and severities.

    Parameters
    ----------
    runs : int
        Test runs per (seed, fault class, severity).
    seeds : int or iterable of int
        A count (seeds 0..K-1) or the seeds themselves.
    severities : sequence of float
        Multiples of each fault class's default size.
    faults : sequence of str
        Fault classes (`fault_preset` names). Held-out healthy runs are always added.
    methods : sequence of str
        Names from `METHODS`.
    healthy_runs : int, optional
        Held-out healthy test runs per seed (default 3 × runs).
    train_runs, samples : int
        Healthy training runs per seed; samples per run at 50 Hz.
    executor : None, "serial", "processes", a concurrent.futures.Executor or a dask.distributed.Client
        None: serial or a local pool of `workers` processes, whichever `choose_executor` finds pays
        (``settings["executor"]`` says which and why).
    progress : callable(n), optional
        Called with 1 after each unit.
    false_alarm_rate : float or None
        The pipeline's run-level false-alarm budget (`DoubleGranularityFDD`), None for plain limits.

    Returns
    -------
    EvaluationResult
    """
    t0 = time.perf_counter()
    seeds = _seeds(seeds)
    faults, severities, methods = list(faults), [float(s) for s in severities], tuple(methods)
    healthy_runs = 3 * runs if healthy_runs is None else healthy_runs
    _check(faults, severities, methods, runs, healthy_runs, samples)
    units = []
    for seed in seeds:
        units.append(Unit(seed, "healthy", None, healthy_runs, samples, train_runs, methods, false_alarm_rate))
        units += [Unit(seed, f, s, runs, samples, train_runs, methods, false_alarm_rate)
                  for f in faults for s in severities]
    if executor is None:
        executor, chosen = choose_executor(len(units), len(seeds), workers)
        workers = min(workers, len(units))
    else:
        chosen = (f"{workers} local process{'es' if workers != 1 else ''}" if executor == "processes"
                  else executor if isinstance(executor, str) else type(executor).__name__)
    results = _map(units, executor, workers, progress)
    records: dict = {}
    truths = {}
    for unit, res in zip(units, results):
        truths[unit.fault] = res["truth"]
        for method, recs in res["records"].items():
            records.setdefault((method, unit.fault, unit.severity), []).extend(recs)
    order = {f: i for i, f in enumerate(["healthy", *faults])}
    keys = sorted(records, key=lambda k: (methods.index(k[0]), order[k[1]], k[2] or 0.0))
    records = {k: records[k] for k in keys}
    rows = [_row(m, f, s, records[(m, f, s)], truths[f]) for m, f, s in keys]
    settings = {"seeds": seeds, "n_seeds": len(seeds), "severities": severities, "faults": faults,
                "methods": list(methods), "runs": runs, "healthy_runs": healthy_runs, "train_runs": train_runs,
                "samples": samples, **SIM, "default_size": DEFAULT_SIZE, "truths": truths,
                "false_alarm_rate": false_alarm_rate}
    return EvaluationResult(settings=settings, rows=rows, records=records,
                            elapsed_s=round(time.perf_counter() - t0, 2), executor=chosen)


def quick_evaluation(seed: int = 0, executor="serial", workers: int = 2) -> EvaluationResult:
    """A small evaluation for the `reproduce` report: 2 runs per class at the default severity, one seed
    (`executor` and `workers` as in `evaluate`)."""
    return evaluate(runs=2, seeds=[seed], severities=(1.0,), healthy_runs=6, executor=executor, workers=workers)
