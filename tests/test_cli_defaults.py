"""Every command-line default that sets a library parameter is that parameter's default, read from the
library (`quadfdd.cli.defaults.Default`), never typed a second time."""

from __future__ import annotations

import inspect
import math

import click
import pytest

from quadfdd.cli import main
from quadfdd.cli.defaults import Default
from quadfdd.cli.pipeline import LIMIT_CHOICE, LIMIT_FORMS
from quadfdd.data.export import export_log
from quadfdd.flight.fleet import diagnose_fleet
from quadfdd.flight.model import FlightFDD, diagnose_log
from quadfdd.logs.flight_log import FlightLog
from quadfdd.logs.read import read_log
from quadfdd.logs.timeline.segments import select_segment
from quadfdd.mavlink.replay import send_flight
from quadfdd.mavlink.stream import mavlink_samples
from quadfdd.model.hybrid.hybrid_model import HybridModel
from quadfdd.monitoring.tep_benchmark import evaluate_tep
from quadfdd.plant.experiment import make_dataset
from quadfdd.rig.study import run_study
from quadfdd.runs.montecarlo import evaluate
from quadfdd.runs.pipeline import DoubleGranularityFDD
from quadfdd.vehicle.sensors import SensorConfig

# (command, option, the library's callable, its parameter, the option's value for the library's default)
SAME = lambda v: v  # noqa: E731
MIRRORS = [
    ("log", "train_seconds", diagnose_log, "train_seconds", SAME),
    ("fleet", "train_seconds", diagnose_fleet, "train_seconds", SAME),
    ("fleet", "workers", diagnose_fleet, "workers", SAME),
    ("log", "onset_margin", FlightLog.before_onset, "margin_s", SAME),
    *[(cmd, "angles", FlightFDD, "angles", SAME) for cmd in ("log", "fleet")],
    *[(cmd, "persistence_s", FlightFDD, "alarm__persistence_s", SAME) for cmd in ("log", "fleet")],
    *[(cmd, "false_alarm_rate", FlightFDD, "calibrator__false_alarm_rate", lambda v: "none" if v is None else f"{v:g}")
      for cmd in ("log", "fleet")],
    *[(cmd, "slow_s", FlightFDD, "alarm__slow_s", lambda v: 0.0 if v is None else v) for cmd in ("log", "fleet")],
    ("live", "timeout", mavlink_samples, "timeout", SAME),
    ("live", "setpoint_wait", mavlink_samples, "setpoint_wait_s", SAME),
    ("replay", "speed", send_flight, "speed", SAME),
    ("model", "sweep", HybridModel, "sweep", SAME),
    ("model", "lag_terms", HybridModel, "lag_terms", lambda v: {True: "on", False: "off"}.get(v, v)),
    ("model", "runs", make_dataset, "healthy_runs", SAME),
    ("model", "seed", make_dataset, "seed", SAME),
    ("simulate", "healthy_runs", make_dataset, "healthy_runs", SAME),
    ("simulate", "faults", make_dataset, "faults", tuple),
    ("simulate", "runs", make_dataset, "runs", SAME),
    ("simulate", "onset", make_dataset, "onset", SAME),
    ("simulate", "seed", make_dataset, "seed", SAME),
    ("simulate", "rates", SensorConfig, "rates", SAME),
    ("tep", "components", evaluate_tep, "n_components", SAME),
    ("tep", "alpha", evaluate_tep, "alpha", SAME),
    ("rig", "seed", run_study, "seed", SAME),
    ("export", "run", export_log, "run", SAME),
    # fit: the parts `DoubleGranularityFDD()` builds (the parts' own defaults where it builds them bare)
    ("fit", "fine", DoubleGranularityFDD, "variables__fine", SAME),
    ("fit", "contribution", DoubleGranularityFDD, "namer__contribution", SAME),
    ("fit", "settle", DoubleGranularityFDD, "window__settle", SAME),
    ("fit", "centering", DoubleGranularityFDD, "centering", SAME),
    ("fit", "decimate", DoubleGranularityFDD, "window__decimate", str),
    ("fit", "limits", DoubleGranularityFDD, "monitor__t2_limit", lambda v: LIMIT_CHOICE[v]),
    ("fit", "false_alarm_rate", DoubleGranularityFDD, "calibrator__false_alarm_rate",
     lambda v: "none" if v is None else f"{v:g}"),
    *[("evaluate", opt, evaluate, opt, SAME) for opt in ("runs", "seeds", "workers")],
    ("evaluate", "severities", evaluate, "severities", lambda v: ",".join(f"{s:g}" for s in v)),
    ("evaluate", "false_alarm_rate", evaluate, "false_alarm_rate", lambda v: "none" if v is None else f"{v:g}"),
]


def _option(command: str, name: str) -> click.Option:
    return next(p for p in main.commands[command].params if p.name == name)


def _library_default(target, name):
    if "__" in name:  # a part's parameter: the part the estimator builds by default
        return target().get_params(deep=True)[name]
    return inspect.signature(target).parameters[name].default


@pytest.mark.parametrize(("command", "option", "target", "name", "cli"), MIRRORS,
                         ids=[f"{c}--{o}" for c, o, *_ in MIRRORS])
def test_each_default_is_the_librarys(command, option, target, name, cli):
    opt = _option(command, option)
    assert isinstance(opt.default, Default), f"{command} --{option} types its default instead of reading it"
    with click.Context(main.commands[command]) as ctx:
        value = opt.get_default(ctx)
    assert value == opt.type_cast_value(ctx, cli(_library_default(target, name)))


def test_every_default_read_from_the_library_is_checked_here():
    """A new option reading a library default is added to `MIRRORS` (and checked above)."""
    listed = {(c, o) for c, o, *_ in MIRRORS}
    found = {(name, p.name) for name, cmd in main.commands.items() for p in cmd.params
             if isinstance(p.default, Default)}
    assert found == listed, (found - listed, listed - found)


@pytest.mark.parametrize("command", ["log", "fleet"])
def test_a_command_without_options_builds_the_default_flight_model(command):
    from quadfdd.cli.flight import _settings

    ctx = main.commands[command].make_context(command, ["x.ulg"])
    _, options, segment = _settings(dict(ctx.params))
    default = FlightFDD()
    assert {k: v for k, v in options.items() if k != "segment"} == {
        k: default.get_params(deep=True)[k] for k in options if k != "segment"}
    # FlightFDD(segment=None) selects with `select_segment`'s thresholds: the options' defaults are those
    assert default.segment is None
    for key, value in segment.items():
        assert math.isclose(value, _library_default(select_segment, key), rel_tol=1e-9), key


def test_help_shows_the_librarys_defaults():
    from click.testing import CliRunner

    out = CliRunner().invoke(main, ["simulate", "--help"]).output
    assert f"[default: {', '.join(_library_default(make_dataset, 'faults'))}]" in " ".join(out.split())
    out = " ".join(CliRunner().invoke(main, ["log", "--help"]).output.split())
    assert f"[default: {FlightFDD().alarm.persistence_s}]" in out


def test_the_estimators_defaults_are_fits(tmp_path):
    """`DoubleGranularityFDD().fit(data)` on 500 Hz data does what `quadfdd fit data` does: decimated to 50 Hz
    after the residuals, the same limits (the plain 99 % ones scaled by the same calibration)."""
    from click.testing import CliRunner

    from quadfdd.data.dataset import read_frame

    data = tmp_path / "h.csv"
    runner = CliRunner()
    assert runner.invoke(main, ["simulate", "--healthy-runs", "6", "--runs", "0", "--samples", "600", "--out",
                                str(data)]).exit_code == 0
    out = runner.invoke(main, ["fit", str(data), "--out", str(tmp_path / "m.zip")])
    assert out.exit_code == 0, out.output
    cli = DoubleGranularityFDD.load(tmp_path / "m.zip")
    lib = DoubleGranularityFDD().fit(read_frame(data))
    assert lib.decimate_ == cli.decimate_ == 10 and lib.variables_ == cli.variables_
    for stage, mon in cli.monitors_.items():
        assert (lib.monitors_[stage].t2_limit_, lib.monitors_[stage].spe_limit_) == pytest.approx(
            (mon.t2_limit_, mon.spe_limit_), rel=1e-12), stage
    assert lib.calibration_ == cli.calibration_


@pytest.mark.parametrize(("command", "option"), [m[:2] for m in MIRRORS], ids=[f"{c}--{o}" for c, o, *_ in MIRRORS])
def test_help_reads_each_default_from_the_source_as_the_library_has_it(command, option):
    """``--help`` reads a default from the source text (no import): the value the import gives."""
    from quadfdd.cli.defaults import UNKNOWN, source_default

    default = _option(command, option).default
    value = source_default(default.target, default.name)
    assert value is not UNKNOWN, f"{default!r}: --help would import the library for it"
    assert value == default.library()


def test_source_default_says_unknown_for_a_default_it_cannot_read():
    from quadfdd.cli.defaults import UNKNOWN, source_default

    assert source_default("quadfdd.flight.model:FlightFDD", "no_such_parameter") is UNKNOWN
    assert source_default("quadfdd.flight.model:NoSuchClass", "x") is UNKNOWN
    assert source_default("click:Option", "default") is UNKNOWN  # not quadfdd's: left to the import
    assert str(Default("quadfdd.flight.model:FlightFDD", "alarm__persistence_s")) == str(FlightFDD().alarm.persistence_s)
    assert source_default("quadfdd.flight.model:FlightFDD", "alarm__no_such_parameter") is UNKNOWN


# ---------------------------------------------------------------------------------------------------------
# The audit: every option of the commands that run the library's estimators is one of
# - read from the library (`MIRRORS`, checked above);
# - passed on with a value that is the library's default (`PASSED_ON`: the click default, and what the command
#   turns it into, against the parameter's default);
# - not a library parameter (`NOT_LIBRARY`, with what it is);
# - a default that differs on purpose (`EXCEPTIONS`, with why; the command then passes its value explicitly).
# A new option fails `test_every_option_is_audited` until it is put in one of them.
AUDITED = ("fit", "diagnose", "evaluate", "log", "fleet", "live")
RADIANS = math.radians
PASSED_ON = [
    # (command, option, the library's callable, its parameter, what the command passes for the option's value)
    ("fit", "airframe", DoubleGranularityFDD, "params", lambda v: None if v == "auto" else v),
    ("evaluate", "healthy_runs", evaluate, "healthy_runs", SAME),
    # neither --serial nor --scheduler: executor=None, the library's choice by the work (the call below checks it)
    ("evaluate", "serial", evaluate, "executor", lambda v: "serial" if v else None),
    ("evaluate", "scheduler", evaluate, "executor", SAME),
    *[(cmd, "keep_unusual", FlightFDD, "keep_unusual", SAME) for cmd in ("log", "fleet")],
    *[(cmd, opt, read_log, opt, SAME) for cmd in ("log", "fleet")
      for opt in ("rate_hz", "battery_voltage", "system", "max_memory")],
    # 'auto' is dropped by `read_options`: read_log's airframe=None, the vehicle the log describes
    *[(cmd, "airframe", read_log, "airframe", lambda v: None if v == "auto" else v) for cmd in ("log", "fleet")],
    *[(cmd, opt, select_segment, opt, SAME) for cmd in ("log", "fleet")
      for opt in ("min_throttle", "max_rate", "min_duration", "skip_start")],
    *[(cmd, "max_tilt_deg", select_segment, "max_tilt", RADIANS) for cmd in ("log", "fleet")],
    ("live", "wait", mavlink_samples, "first_timeout", SAME),
    ("live", "max_samples", mavlink_samples, "max_samples", SAME),
    ("live", "battery_voltage", mavlink_samples, "battery_voltage", SAME),
]
NOT_LIBRARY = {
    "healthy_data": "the input file", "model": "the model file", "data": "the input file",
    "files": "the input files", "patterns": "the input files", "url": "the stream's address (given, no default)",
    "model_path": "a model file loaded instead of fitting one", "model_paths": "the model files (required)",
    "train": "the training logs, read and fitted on (`fit_healthy`)",
    "out": "where the output goes", "report_dir": "where the report goes", "save_path": "where the model goes",
    "force": "whether an output may replace a file", "as_json": "the output's form", "wide": "the table's width",
    "series": "what the JSON holds", "verbose": "what the terminal shows", "quiet": "what the terminal shows",
    "first_seed": "the first of the seeds the library takes as a list (`evaluate(seeds=...)`: 0.. by default)",
    "faults": "None: the library's own FAULT_CLASSES, passed as they are (tested by the call below)",
    "methods": "None: the library's own DEFAULT_METHODS, passed as they are (tested by the call below)",
    "systems": "which vehicles of the link: `mavlink_samples`' system/vehicles, as the models say",
    "all_systems": "which vehicles of the link: `mavlink_samples`' vehicles='all'",
    "notify": "what the command sends back on the link (STATUSTEXT), no library parameter",
}
EXCEPTIONS = {
    ("fleet", "serial"): "without --serial or --scheduler the command times the first log and chooses serial or a "
                         "local cluster (`diagnose_fleet_measured`, the library's function for that choice); "
                         "`diagnose_fleet` itself defaults to executor='serial', what --serial gives",
    ("fleet", "scheduler"): "as --serial: a Dask client as `diagnose_fleet`'s executor",
}


def test_every_option_is_audited():
    mirrored = {(c, o) for c, o, *_ in MIRRORS}
    passed = {(c, o) for c, o, *_ in PASSED_ON}
    for command in AUDITED:
        for p in main.commands[command].params:
            key = (command, p.name)
            places = [key in mirrored, key in passed, p.name in NOT_LIBRARY, key in EXCEPTIONS]
            assert sum(places) >= 1, f"{command} --{p.name}: not audited (MIRRORS, PASSED_ON, NOT_LIBRARY, EXCEPTIONS)"
            assert sum(places[:2]) + places[3] <= 1, f"{command} --{p.name} is audited twice"


@pytest.mark.parametrize(("command", "option", "target", "name", "to_library"), PASSED_ON,
                         ids=[f"{c}--{o}" for c, o, *_ in PASSED_ON])
def test_each_option_passed_on_is_the_librarys_default(command, option, target, name, to_library):
    opt = _option(command, option)
    assert not isinstance(opt.default, Default)
    with click.Context(main.commands[command]) as ctx:
        value = opt.type_cast_value(ctx, opt.get_default(ctx))
    library = _library_default(target, name)
    assert to_library(value) == pytest.approx(library) if isinstance(library, float) else to_library(value) == library


def _comparable(params: dict) -> dict:
    """`get_params(deep=True)` without the part objects (their parameters are there as ``part__name``)."""
    return {k: v for k, v in params.items() if "__" in k or not hasattr(v, "get_params")}


def test_fit_without_options_fits_the_librarys_default_estimator(monkeypatch, tmp_path):
    """`quadfdd fit DATA` fits `DoubleGranularityFDD()`: every parameter, the parts' too (the estimator the
    command built is caught as it is fitted)."""
    import pandas as pd

    import quadfdd.data.dataset as dataset

    built = []

    def caught(self, frame, flights=None):
        built.append(self)
        raise KeyboardInterrupt

    monkeypatch.setattr(dataset, "read_frame", lambda path: pd.DataFrame({"run": [0, 0], "t": [0.0, 0.1]}))
    monkeypatch.setattr(DoubleGranularityFDD, "fit", caught)
    from click.testing import CliRunner

    monkeypatch.chdir(tmp_path)
    CliRunner().invoke(main, ["fit", "x.csv"])
    assert len(built) == 1
    assert _comparable(built[0].get_params(deep=True)) == _comparable(DoubleGranularityFDD().get_params(deep=True))
    # and each --limits choice is a form the monitor takes
    for form in LIMIT_FORMS.values():
        DoubleGranularityFDD().set_params(**{f"monitor__{k}": v for k, v in form.items()})._validate_params()


def test_evaluate_without_options_calls_the_library_with_its_defaults(monkeypatch):
    import functools

    import quadfdd.runs.montecarlo as montecarlo

    called = {}

    @functools.wraps(evaluate)  # the options read their defaults from its signature
    def caught(**kwargs):
        called.update(kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(montecarlo, "evaluate", caught)
    from click.testing import CliRunner

    CliRunner().invoke(main, ["evaluate", "-q"])
    assert called, "evaluate was not called"
    signature = inspect.signature(evaluate).parameters
    for name, value in called.items():
        if name == "progress":  # the command's progress bar
            continue
        library = signature[name].default
        if name == "seeds":  # a count is the seeds 0..K-1
            library = list(range(library))
        if isinstance(library, tuple):
            value = tuple(value)
        assert value == library, name


def test_the_estimators_default_airframe_is_the_commands(tmp_path):
    """`params=None` takes the motor order from the data as `fit --airframe auto` does: the Quanser stand
    for simulated data, quad-x for an exported log (no *_true columns)."""
    sim = make_dataset(4, [], 0, samples=600, seed=1, log_rate=500)
    assert DoubleGranularityFDD().fit(sim).params_.airframe.name == "quanser-hover"
    log = sim[[c for c in sim.columns if not c.endswith("_true")]]
    fitted = DoubleGranularityFDD().fit(log)
    assert fitted.params_.airframe.name == "quad-x" and fitted.params is None
    fitted.save(tmp_path / "m.zip")
    assert DoubleGranularityFDD.load(tmp_path / "m.zip").params_.airframe.name == "quad-x"


def test_evaluates_help_names_the_librarys_default_faults_and_methods():
    """--faults and --methods default to the library's lists (None is passed on); their help, which spells
    them for a reader, names exactly those."""
    import re

    from quadfdd.runs.methods import DEFAULT_METHODS, METHODS
    from quadfdd.runs.montecarlo import FAULT_CLASSES

    faults_help = _option("evaluate", "faults").help
    named = re.search(r"default: (.*)\)", faults_help).group(1).split(", ")
    expanded = []
    for n in named:  # rotor:1-4 -> rotor:1 ... rotor:4
        m = re.fullmatch(r"(\w+):(\d)-(\d)", n)
        expanded += [f"{m[1]}:{i}" for i in range(int(m[2]), int(m[3]) + 1)] if m else [n]
    assert expanded == list(FAULT_CLASSES)
    left_out = re.search(r"all but the modes (.*), which", _option("evaluate", "methods").help).group(1).split(", ")
    assert [m for m in METHODS if m not in left_out] == list(DEFAULT_METHODS)
