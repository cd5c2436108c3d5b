"""Every command-line default that sets a library parameter is that parameter's default, read from the
library (`quadfdd.cli.defaults.Default`), never typed a second time."""

from __future__ import annotations

import inspect
import math

import click
import pytest

from quadfdd.cli import main
from quadfdd.cli.defaults import Default
from quadfdd.data.export import export_log
from quadfdd.fdd.budget.calibrator import Calibrator
from quadfdd.fdd.namer import Namer
from quadfdd.fdd.run_window import RunWindow
from quadfdd.flight.fleet import diagnose_fleet
from quadfdd.flight.model import FlightFDD, diagnose_log
from quadfdd.logs.flight_log import FlightLog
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
    ("fit", "contribution", Namer, "contribution", SAME),
    ("fit", "settle", RunWindow, "settle", SAME),
    ("fit", "centering", DoubleGranularityFDD, "centering", SAME),
    ("fit", "decimate", RunWindow, "decimate", str),
    ("fit", "false_alarm_rate", Calibrator, "false_alarm_rate", lambda v: "none" if v is None else f"{v:g}"),
    *[("evaluate", opt, evaluate, opt, SAME) for opt in ("runs", "seeds", "workers")],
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
