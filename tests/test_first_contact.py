"""What a newcomer meets first, each friction with its test: the first `quadfdd log FILE` says what a
calibrated verdict needs, a rate error names --rate, `fit` never replaces an earlier model silently, the
notes come grouped in a fixed order, a recorded stream is not "listened on", the evaluation bar shows no
time it cannot keep."""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

import flight_sim as fs
from cli_invoke import run
from quadfdd.cli import main
from quadfdd.flight.scoring.notes import NOTE_GROUPS, grouped, note_group


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    pytest.importorskip("pyulog")
    return fs.write_hover_ulog(tmp_path_factory.mktemp("first") / "flight.ulg", 31)


def test_the_first_log_says_what_to_train_on_in_the_verdict_line(flight):
    from quadfdd.fdd.budget.peak_limits import MIN_GROUPS
    from quadfdd.flight.model import FlightFDD

    out = run("log", flight)
    assert out.exit_code == 0, out.output
    first = out.stdout.splitlines()[0]
    need = MIN_GROUPS * FlightFDD().calibrator.block_s  # seconds of steady healthy flight the budget needs
    assert first.startswith("flight.ulg: inconclusive: the false-alarm budget cannot be calibrated on the first")
    amount = f"{need:g} s" if need < 60 else f"{need / 60:g} min ({need:g} s)"  # minutes only past one
    assert first.endswith(f"give --train with healthy flights of this vehicle, at least {amount} of steady flight "
                          "in all")
    # no field reads as "no alarm" beside the verdict: the episodes of every rule are counted
    assert "alarm rate" not in out.stdout and "alarm episode" in out.stdout.splitlines()[2]


def test_notes_come_grouped_in_a_fixed_order(flight):
    out = run("log", flight).stdout.splitlines()
    heads = [line.strip()[len("about the "):-1] for line in out if line.startswith("  about the ")]
    assert heads and heads == [g for g in NOTE_GROUPS if g in heads]
    assert {"data", "calibration", "stages"} <= set(heads)
    assert note_group("false-alarm budget not calibrated (10 s ...)") == "calibration"
    assert note_group("motor stage uses the effectiveness variables (r_trim1)") == "stages"
    assert note_group("training log a.ulg: labelled fault onset at 3.000 s") == "training"
    assert note_group("vehicle_attitude: 101 sample(s) with NaN") == "data"
    shuffled = ["motor stage absent: x", "a reader note", "take-off: the climb", "false-alarm budget 0.01", "b"]
    assert grouped(shuffled) == [("data", ["a reader note", "b"]), ("training", ["take-off: the climb"]),
                                 ("calibration", ["false-alarm budget 0.01"]), ("stages", ["motor stage absent: x"])]


def test_a_rate_error_names_the_option(flight):
    for bad in ("-5", "0", "nan"):
        out = run("log", flight, "--rate", bad)
        assert out.exit_code == 2 and "'--rate'" in out.output and "rate_hz" not in out.output, out.output


def test_fit_never_replaces_an_earlier_model_silently(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run("simulate", "--healthy-runs", "3", "--runs", "0", "--samples", "300", "--out", "h.csv").exit_code == 0
    first = run("fit", "h.csv")
    assert first.exit_code == 0, first.output
    before = (tmp_path / "model.zip").read_bytes()
    again = run("fit", "h.csv", "--settle", "0.1")
    assert again.exit_code == 2 and again.output.count("\n") == 1, again.output
    assert "model.zip exists (an earlier model); give --out NEW.zip" in again.output
    assert (tmp_path / "model.zip").read_bytes() == before
    for args in (["--out", "model.zip"], ["--force"]):  # named, or forced: replaced
        assert run("fit", "h.csv", "--settle", "0.1", *args).exit_code == 0
    assert (tmp_path / "model.zip").read_bytes() != before


def test_a_recorded_stream_is_read_not_listened_on(tmp_path):
    pytest.importorskip("pymavlink")
    pytest.importorskip("pyulog")
    good = [fs.write_hover_ulog(tmp_path / f"g{k}.ulg", 40 + k) for k in range(2)]
    x = fs.write_hover_ulog(tmp_path / "x.ulg", 42, duration=20.0)
    model = tmp_path / "m.zip"
    assert run("log", x, "--train", good[0], "--train", good[1], "--save", model).exit_code == 0
    assert run("replay", x, tmp_path / "x.tlog").exit_code == 0
    out = run("live", tmp_path / "x.tlog", "--model", model)
    assert out.exit_code == 0, out.output
    assert out.stderr.startswith(f"reading the recorded {tmp_path / 'x.tlog'} (stages ")
    assert "listening on" not in out.stderr


def test_the_evaluation_bar_shows_its_position_not_a_time_left(monkeypatch):
    import click

    from quadfdd.core import progress

    seen = {}

    class Bar:
        def __init__(self, **kw):
            seen.update(kw)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def update(self, n=1):
            pass

    monkeypatch.setattr(progress, "_interactive", lambda: True)
    monkeypatch.setattr(click, "progressbar", Bar)
    from quadfdd.runs import montecarlo

    @functools.wraps(montecarlo.evaluate)  # its signature: the options read their defaults from it
    def stop(**kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(montecarlo, "evaluate", stop)
    run("evaluate", "--seeds", "1", "--runs", "1", "--serial")
    assert seen["show_eta"] is False and seen["show_pos"] is True


def test_fleet_chooses_its_executor_by_the_measured_work(tmp_path, monkeypatch):
    from concurrent.futures import ThreadPoolExecutor

    from quadfdd.flight import fleet

    pays = fleet.DASK_PAYS_S
    assert fleet.choose_fleet_executor(6, 0.5, 2, cpus=2)[0] == "serial"  # 3 s of work: a cluster costs more
    assert fleet.choose_fleet_executor(int(pays) + 1, 1.0, 2, cpus=2)[0] == "dask"
    assert fleet.choose_fleet_executor(1000, 1.0, 1, cpus=2)[0] == "serial"  # one worker
    assert fleet.choose_fleet_executor(1000, 1.0, 2, cpus=1)[0] == "serial"  # one usable core
    pytest.importorskip("pyulog")
    paths = [str(fs.write_hover_ulog(tmp_path / f"l{k}.ulg", 50 + k, duration=25.0)) for k in range(3)]

    class Pool(ThreadPoolExecutor):
        started = 0

        def close(self):
            self.shutdown()

    def start():
        Pool.started += 1
        return Pool(2)

    serial = fleet.diagnose_fleet(paths, executor="serial")
    small, why = fleet.diagnose_fleet_measured(paths, start_cluster=start)
    assert Pool.started == 0 and why.startswith("serial (2 more log(s)") and small.scores == serial.scores
    monkeypatch.setattr(fleet, "DASK_PAYS_S", 0.0)
    monkeypatch.setattr("quadfdd.core.threads.usable_cores", lambda: 2)
    big, why = fleet.diagnose_fleet_measured(paths, start_cluster=start)
    assert Pool.started == 1 and why.startswith("a local Dask cluster") and big.scores == serial.scores


def test_a_model_that_is_missing_or_no_model_says_what_a_model_is(tmp_path):
    """`diagnose nothere.zip ...` and `diagnose data.csv data.csv` say what a model file is, not 'bundle'."""
    data = tmp_path / "d.csv"
    data.write_text("run,t\n0,0\n")
    for model, status in ((tmp_path / "nothere.zip", 2), (data, 1)):
        out = run("diagnose", model, data)
        assert out.exit_code == status and out.output.count("\n") == 1, out.output
        assert "bundle" not in out.output and "'quadfdd fit'" in out.output and "--save" in out.output, out.output


def test_diagnose_with_its_arguments_swapped_is_told_the_order(tmp_path):
    (tmp_path / "m.zip").write_bytes(b"")
    (tmp_path / "d.csv").write_text("run,t\n0,0\n")
    out = run("diagnose", tmp_path / "d.csv", tmp_path / "m.zip")
    assert out.exit_code == 2 and out.output.count("\n") == 1, out.output
    assert "the model comes first" in out.output and "MODEL DATA" in out.output


def test_fitting_on_runs_labelled_as_faults_says_so(tmp_path, monkeypatch):
    """`quadfdd fit test.csv` (the faulty runs by mistake) fits, but says the faults were taken for healthy; the
    note stays with the model (diagnose repeats it)."""
    monkeypatch.chdir(tmp_path)
    assert run("simulate", "--healthy-runs", "3", "--fault", "A", "--runs", "1", "--samples", "200",
               "--out", "mixed.csv").exit_code == 0
    out = run("fit", "mixed.csv", "--out", "m.zip")
    assert out.exit_code == 0, out.output
    assert "the training data hold 1 run(s) labelled as faults (A: 1)" in out.output and "--healthy-runs" in out.output
    assert "labelled as faults" in run("diagnose", "m.zip", "mixed.csv").output
    # healthy training data get no note: tests/test_pipeline.py (a model fitted on them has none)


def test_the_top_help_lists_every_command_once_by_what_it_is_for_and_says_where_to_start():
    from quadfdd.cli import SECTIONS

    out = run("--help")
    assert out.exit_code == 0
    lines = out.output.splitlines()
    listed = [line.split()[0] for line in lines if line.startswith("  ") and line.split()[0] in main.commands]
    assert sorted(listed) == sorted(main.commands) and listed[0] == "reproduce"
    for title, _ in SECTIONS:
        assert f"{title}:" in lines
    assert not [line for line in lines if line.rstrip().endswith("...") and "Usage:" not in line]  # none cut short
    assert max(len(line) for line in lines) <= 80
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    assert "'quadfdd reproduce --out report'" in out.output and "quadfdd reproduce --out report" in readme


def test_a_commands_time_counts_from_its_start(monkeypatch):
    """The time `reproduce` and `evaluate` print is the command's (its imports too), not the library call's."""
    import time

    import click
    from click.testing import CliRunner

    from quadfdd.core import progress as show

    @click.command()
    @show.verbosity_options
    def command():
        click.echo(f"{show.elapsed():.1f}")

    clock = iter([100.0, 107.5])
    monkeypatch.setattr(time, "perf_counter", lambda: next(clock))
    assert CliRunner().invoke(command, []).output.strip() == "7.5"
    assert show.elapsed() == 0.0  # outside a command


def test_a_dataset_and_a_flight_log_given_to_each_others_command_are_told_where_they_go(tmp_path, flight):
    data = tmp_path / "d.csv"
    data.write_text("run,t\n0,0\n")
    out = run("log", data)
    assert out.exit_code == 2 and out.output.count("\n") == 1, out.output
    assert "is a dataset, not a flight log" in out.output and "quadfdd diagnose MODEL d.csv" in out.output
    for args in (["fit", flight, "--out", tmp_path / "m.zip"], ["diagnose", tmp_path / "m.zip", flight]):
        out = run(*args)
        assert out.exit_code == 2 and out.output.count("\n") == 1, out.output
        assert "is a flight log, not a dataset" in out.output and "quadfdd export flight.ulg" in out.output


def test_a_folder_or_a_model_given_as_a_log_is_told_what_to_give(tmp_path, flight):
    """`quadfdd log FOLDER` said only "File 'FOLDER' is a directory"; `quadfdd log model.zip` its first bytes."""
    for command, hint in (("log", f"'quadfdd fleet {tmp_path}' scores every log under it"),
                          ("logs-info", f"give the logs in it ('{tmp_path}/*')")):
        out = run(command, tmp_path)
        assert out.exit_code == 2 and out.output.count("\n") == 1, out.output
        assert f"{tmp_path} is a folder, not a log file; {hint}" in out.output, out.output
    model = tmp_path / "m.zip"
    assert run("log", flight, "--train", flight, "--save", model).exit_code == 0
    out = run("log", model)
    assert out.exit_code == 1 and out.output.count("\n") == 1, out.output
    assert "is not a recognised flight log" in out.output and "a quadfdd model (a zip) is given with --model" in out.output


def test_a_missing_optional_package_names_the_extra_and_what_to_install_without_the_project(monkeypatch):
    """The message said "pip install 'quadfdd[logs]'": quadfdd is installed from its folder (README), and that line
    asks the package index for another project of that name; it names the extra's packages as declared."""
    import sys

    from quadfdd.core.errors import MissingDependencyError, extra_requirements, require

    monkeypatch.setitem(sys.modules, "pyulog", None)  # an import of it raises ImportError
    with pytest.raises(MissingDependencyError) as got:
        require("pyulog", "logs")
    assert extra_requirements("logs") and all(f"'{r}'" in str(got.value) for r in extra_requirements("logs"))
    assert "pip install -e '.[logs]' in the project's folder" in str(got.value)
    assert any(r.startswith("pyulog") for r in extra_requirements("logs")) and extra_requirements("nothing") == []


def test_a_dataset_written_under_a_flight_logs_name_is_told_a_datasets_suffixes(tmp_path, flight):
    """`simulate --out x.ulg` and `export LOG --out x.BIN` were told "x.ulg is a flight log, not a dataset: 'quadfdd log
    x.ulg' scores it", advice about reading a log for a path about to be written."""
    for args in (["simulate", "--healthy-runs", "1", "--runs", "0", "--samples", "20", "--out", tmp_path / "x.ulg"],
                 ["export", flight, "--out", tmp_path / "x.BIN"]):
        out = run(*args)
        assert out.exit_code == 2 and out.output.count("\n") == 1, out.output
        assert "a dataset is written as .csv or .parquet, not as a flight log" in out.output, out.output
        assert "quadfdd log" not in out.output and not list(tmp_path.glob("x.*"))
