"""Safe output: what may be written, atomic writes, report folders, and the commands that use them."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cli_invoke import one_line, run
from quadfdd.core.bundle_format import is_quadfdd_bundle
from quadfdd.core.errors import QuadfddError, UsageError
from quadfdd.core.output import (
    REPORT_MARKER,
    atomic_write,
    check_output,
    check_report_folder,
    report_folder,
    staged_report,
    write_text,
    writes_report,
)
from quadfdd.core.persist import save_bundle
from quadfdd.data.dataset import write_frame


@pytest.fixture
def model_file(tmp_path):
    return save_bundle(tmp_path / "old_model.zip", "thing", {"a": 1}, {"x": np.arange(3.0)})


# ----------------------------------------------------------------------------- check_output
def test_new_path_and_existing_model_are_accepted(tmp_path, model_file):
    assert check_output(tmp_path / "new.zip", kind="model") == tmp_path / "new.zip"
    assert check_output(model_file, kind="model") == model_file


def test_special_files_are_refused(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(UsageError, match="FIFO"):
        check_output(fifo)
    with pytest.raises(UsageError, match="device node"):
        check_output("/dev/null", kind="model", force=True)
    with pytest.raises(UsageError, match="folder"):
        check_output(tmp_path)
    target = tmp_path / "target.zip"
    target.write_bytes(b"x")
    (tmp_path / "link.zip").symlink_to(target)
    with pytest.raises(UsageError, match="symbolic link"):
        check_output(tmp_path / "link.zip", force=True)
    with pytest.raises(UsageError, match="empty"):
        check_output("")
    with pytest.raises(UsageError, match="does not exist"):
        check_output(tmp_path / "nowhere" / "m.zip")


def test_an_input_is_refused_by_any_name(tmp_path, monkeypatch):
    data = tmp_path / "data.csv"
    data.write_text("t\n0\n")
    os.link(data, tmp_path / "hardlink.csv")
    (tmp_path / "sub").mkdir()
    monkeypatch.chdir(tmp_path / "sub")
    for spelling in (data, "../data.csv", tmp_path / "sub" / ".." / "data.csv", tmp_path / "hardlink.csv"):
        with pytest.raises(UsageError, match="is the input"):
            check_output(spelling, inputs=[data], kind="dataset", force=True)


def test_a_file_that_is_not_a_model_needs_force(tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("precious")
    with pytest.raises(UsageError, match="not a quadfdd model.*--force"):
        check_output(notes, kind="model")
    assert check_output(notes, kind="model", force=True) == notes
    assert not is_quadfdd_bundle(notes)
    fake = tmp_path / "fake.zip"
    with zipfile.ZipFile(fake, "w") as zf:
        zf.writestr("meta.json", '{"format": "other"}')
    assert not is_quadfdd_bundle(fake)


# ----------------------------------------------------------------------------- atomic writes
@pytest.mark.parametrize("exc", [KeyboardInterrupt, RuntimeError, OSError])
def test_an_interrupted_write_leaves_the_old_file_and_no_temporary(tmp_path, exc):
    path = tmp_path / "out.txt"
    path.write_text("old")
    with pytest.raises((exc, QuadfddError)):
        with atomic_write(path) as tmp:
            tmp.write_text("half")
            raise exc("stop")
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_atomic_write_replaces_on_success_with_ordinary_permissions(tmp_path):
    path = tmp_path / "out.txt"
    with atomic_write(path) as tmp:
        tmp.write_text("new")
    assert path.read_text() == "new"
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


def test_an_interrupt_inside_a_bundle_or_dataset_write_leaves_nothing(tmp_path, monkeypatch):
    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(zipfile.ZipFile, "writestr", interrupt)
    with pytest.raises(KeyboardInterrupt):
        save_bundle(tmp_path / "m.zip", "thing", {}, {"x": np.zeros(2)})
    monkeypatch.setattr(pd.DataFrame, "to_csv", interrupt)
    with pytest.raises(KeyboardInterrupt):
        write_frame(pd.DataFrame({"t": [0.0]}), tmp_path / "d.csv")
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- report folders
def test_report_folders_are_new_empty_or_previous_reports(tmp_path):
    fresh = report_folder(tmp_path / "rep")
    assert (fresh / REPORT_MARKER).is_file()
    (fresh / "index.html").write_text("old report")
    assert report_folder(fresh) == fresh  # a previous report may be replaced
    (tmp_path / "empty").mkdir()
    assert report_folder(tmp_path / "empty").is_dir()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "index.html").write_text("my own page")
    with pytest.raises(UsageError, match="not a previous quadfdd report"):
        check_report_folder(mine)
    assert (mine / "index.html").read_text() == "my own page"
    legacy = tmp_path / "legacy"  # a report written before the marker existed
    legacy.mkdir()
    (legacy / "index.html").write_text("<!doctype html><html><head><meta charset='utf-8'><title>quadfdd log</title>")
    (legacy / "scores.json").write_text("{}")
    assert check_report_folder(legacy) == legacy
    (tmp_path / "file").write_text("x")
    with pytest.raises(UsageError, match="not a folder"):
        check_report_folder(tmp_path / "file")


@writes_report()
def _two_file_report(out, text, fail=False):
    write_text(out / "a.txt", text)
    if fail:
        raise KeyboardInterrupt
    return write_text(out / "index.html", text)


def test_a_report_is_put_in_place_whole_or_not_at_all(tmp_path):
    report = tmp_path / "R"
    assert _two_file_report(report, "first") == report / "index.html"
    (report / "stale.png").write_text("a chart of an earlier report")
    with pytest.raises(KeyboardInterrupt):
        _two_file_report(report, "second", fail=True)
    assert [(p.name, p.read_text()) for p in sorted(report.glob("[!.]*"))] == [
        ("a.txt", "first"), ("index.html", "first"), ("stale.png", "a chart of an earlier report")]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["R"]  # no staging folder, no temporary file
    _two_file_report(report, "third")  # the new report replaces the folder: nothing of the old one stays
    assert sorted(p.name for p in report.iterdir()) == [REPORT_MARKER, "a.txt", "index.html"]
    assert (report / "a.txt").read_text() == "third"


def test_a_killed_report_is_cleaned_up_by_the_next_one(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True)
    left = tmp_path / f".R.{dead.stdout.strip()}-0123abcd.partial"  # a killed writer's folder, as named
    left.mkdir()
    (left / REPORT_MARKER).write_text("")
    (left / ".x.png.0123abcd.tmp").write_text("half a chart")
    mine = tmp_path / ".notes.partial"  # not a report's staging folder: kept
    mine.mkdir()
    with staged_report(tmp_path / "R") as staging:
        assert staging.parent == tmp_path and staging.name.endswith(".partial")
        write_text(staging / "index.html", "x")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".notes.partial", "R"]


@pytest.mark.parametrize("length", [242, 250, 255])
def test_long_output_names_are_written_and_too_long_ones_refused_first(tmp_path, length):
    name = "a" * (length - 4) + ".csv"
    assert check_output(tmp_path / name) == tmp_path / name
    write_text(tmp_path / name, "x")  # the temporary name beside it is cut to stay valid
    with staged_report(tmp_path / name[:-4]) as staging:
        write_text(staging / "index.html", "x")
    assert sorted(len(p.name) for p in tmp_path.iterdir()) == sorted([length, length - 4])
    with pytest.raises(UsageError, match="256 bytes"):
        check_output(tmp_path / ("b" * 256))
    with pytest.raises(UsageError, match="256 bytes"):
        check_report_folder(tmp_path / ("b" * 256))
    with pytest.raises(UsageError, match="cannot inspect"):
        check_output(tmp_path.joinpath(*["c" * 200] * 25))  # over PATH_MAX


def test_a_folder_that_cannot_be_written_is_refused_before_the_work(tmp_path, monkeypatch, small_data):
    folder = tmp_path / "read-only"
    folder.mkdir()
    folder.chmod(0o555)
    if os.access(folder, os.W_OK):  # root writes anyway: the system refuses as a read-only mount would
        real_open = os.open

        def refusing_open(path, *args, **kwargs):
            if Path(path).parent == folder:
                raise OSError(30, "Read-only file system", str(path))
            return real_open(path, *args, **kwargs)

        monkeypatch.setattr(os, "open", refusing_open)
    try:
        with pytest.raises(UsageError, match="cannot write in"):
            check_output(folder / "m.zip", kind="model")
        with pytest.raises(UsageError, match="cannot write in"):
            check_report_folder(folder / "R")
        one_line(run("fit", small_data, "--out", folder / "m.zip"), 2, "cannot write in")
    finally:
        folder.chmod(0o755)
    assert list(folder.iterdir()) == []


# ----------------------------------------------------------------------------- the commands
def test_a_path_over_path_max_is_one_usage_line(tmp_path):
    deep = str(tmp_path.joinpath(*["d" * 200] * 25, "data.csv"))  # over PATH_MAX (4096 on Linux)
    one_line(run("fit", deep, "--out", tmp_path / "m.zip"), 2, "too long")
    one_line(run("logs-info", deep), 2, "too long")


@pytest.mark.parametrize("fails", [True, False])
def test_library_warnings_never_come_before_the_error_line(tmp_path, fails):
    # in a fresh process: pytest would catch the warnings itself
    code = ("import sys, warnings\n"
            "import numpy as np\n"
            "from quadfdd.core.errors import QuadfddError\n"
            "from quadfdd.data import dataset\n"
            "def noisy_read(path, *args, **kwargs):\n"
            "    np.log(np.zeros(1))  # numpy: divide by zero\n"
            "    warnings.warn('a pandas-like warning', FutureWarning, stacklevel=1)\n"
            f"    if {fails}: raise QuadfddError(f'{{path}} cannot be read')\n"
            "    sys.exit(0)\n"
            "dataset.read_frame = noisy_read\n"
            "from quadfdd.cli import run\n"
            f"sys.argv = ['quadfdd', 'fit', {str(tmp_path / 'd.csv')!r}, '--out', {str(tmp_path / 'm.zip')!r}]\n"
            "run()\n")
    (tmp_path / "d.csv").write_text("t\n0\n")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    if fails:
        assert done.returncode == 1 and done.stderr.splitlines() == [f"Error: {tmp_path / 'd.csv'} cannot be read"]
    else:  # a command that succeeds shows them
        assert done.returncode == 0 and "RuntimeWarning" in done.stderr and "FutureWarning" in done.stderr


@pytest.fixture(scope="module")
def small_data(tmp_path_factory):
    folder = tmp_path_factory.mktemp("data")
    out = run("simulate", "--healthy-runs", "3", "--runs", "0", "--samples", "600", "--out", folder / "h.csv")
    assert out.exit_code == 0, out.output
    return folder / "h.csv"


def test_fit_refuses_to_write_over_its_input_or_a_foreign_file(small_data, tmp_path):
    before = small_data.read_bytes()
    one_line(run("fit", small_data, "--out", small_data), 2, "is the input")
    one_line(run("fit", small_data, "--out", small_data.parent / "." / small_data.name), 2, "is the input")
    assert small_data.read_bytes() == before
    notes = tmp_path / "notes.zip"
    notes.write_text("precious")
    one_line(run("fit", small_data, "--out", notes), 2, "not a quadfdd model", "--force")
    assert notes.read_text() == "precious"
    one_line(run("fit", small_data, "--out", "/dev/null", "--force"), 2, "device node")
    one_line(run("fit", small_data, "--out", ""), 2, "empty")
    assert run("fit", small_data, "--out", notes, "--force").exit_code == 0
    assert is_quadfdd_bundle(notes)


def test_diagnose_refuses_a_foreign_report_folder_before_working(small_data, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "index.html").write_text("my own page")
    one_line(run("diagnose", tmp_path / "nothere.zip", small_data, "--report", mine), 2, "not a previous quadfdd report")
    assert (mine / "index.html").read_text() == "my own page"


def test_log_refuses_to_save_over_a_log(tmp_path):
    # refused before any log is read: the files need not even be valid logs
    for name in ("x.ulg", "t.ulg"):
        (tmp_path / name).write_bytes(b"not read")
    x, t = tmp_path / "x.ulg", tmp_path / "t.ulg"
    one_line(run("log", x, "--train", t, "--save", t), 2, "is the input")
    one_line(run("log", x, "--train", t, "--save", x), 2, "is the input")
    one_line(run("log", x, "--train", t, "--save", tmp_path / "m.zip", "--report", tmp_path), 2,
             "not a previous quadfdd report")
    assert not (tmp_path / "m.zip").exists()
    assert x.read_bytes() == t.read_bytes() == b"not read"


def test_a_report_folder_holding_the_inputs_is_refused_before_anything_is_read(tmp_path):
    # R is a previous report; the log and the model were saved in it: the folder swap would remove both
    report = report_folder(tmp_path / "R")
    log, model = report / "c.BIN", report / "m.zip"
    log.write_bytes(b"a log")
    model.write_bytes(b"a model")
    one_line(run("log", log, "--model", model, "--report", report), 2, "holds", "c.BIN")
    one_line(run("log", tmp_path / "x.ulg", "--model", model, "--report", report), 2, "holds", "m.zip")
    one_line(run("log", tmp_path / "x.ulg", "--train", tmp_path / "t.ulg", "--save", report / "new.zip",
                 "--report", report), 2, "holds", "new.zip")  # an output the swap would take away too
    one_line(run("diagnose", model, tmp_path / "d.csv", "--report", report), 2, "holds", "m.zip")
    link = tmp_path / "c.BIN"  # a symbolic link to a file inside the folder: the file would go
    link.symlink_to(log)
    one_line(run("log", link, "--model", tmp_path / "m.zip", "--report", report / "." / ""), 2, "holds")
    assert log.read_bytes() == b"a log" and model.read_bytes() == b"a model"
    assert check_report_folder(report, inputs=[tmp_path / "elsewhere.BIN", None]) == report


@pytest.mark.parametrize("args, fragment", [
    (["--seed", "-1"], "--seed"),
    (["--severity", "nan"], "not a finite number"),
    (["--onset", "nan"], "not a finite number"),
    (["--onset", "inf"], "not a finite number"),
    (["--log-rate", "0"], "must be > 0"),
    (["--fault", ""], "must not be empty"),
    (["--fault", "Z"], "unknown fault 'Z'"),
    (["--samples", "100000000"], "GiB of memory"),
    (["--out", "/dev/null"], "device node"),
])
def test_simulate_values_are_usage_errors(tmp_path, args, fragment):
    out = run("simulate", *(["--out", tmp_path / "d.csv"] if "--out" not in args else []), *args)
    assert out.exit_code == 2 and fragment in out.output and "Traceback" not in out.output, out.output
    assert not (tmp_path / "d.csv").exists()


def test_live_battery_voltage_must_be_positive(tmp_path):
    for value in ("-12", "nan", "0"):
        out = run("live", "udpin:127.0.0.1:1", "--model", tmp_path / "m.zip", "--battery-voltage", value)
        assert out.exit_code == 2 and "--battery-voltage" in out.output, out.output


@pytest.mark.parametrize("command", ["log", "logs-info", "export", "fleet"])
@pytest.mark.parametrize("args", [["--battery-voltage", "nan"], ["--battery-voltage", "-1"], ["--min-throttle", "nan"],
                                  ["--max-rate", "inf"], ["--skip-start", "-1"], ["--false-alarm-rate", "1e-300"]])
def test_flight_log_option_values_are_usage_errors(tmp_path, command, args):
    """A NaN battery voltage was taken silently, a NaN threshold refused only after the logs were read (status 1),
    and a budget of 1e-300 ended in 'math domain error' (1 - share rounds to 1): each is a bad option value (2)."""
    if args[0] == "--false-alarm-rate" and command in ("logs-info", "export"):
        pytest.skip("no budget there")
    extra = ["--out", tmp_path / "x.csv"] if command == "export" else []
    (tmp_path / "x.ulg").write_bytes(b"")  # the option is refused before the file is looked at
    out = run(command, tmp_path / "x.ulg", *extra, *args)
    assert out.exit_code == 2 and args[0] in out.output and "Traceback" not in out.output, out.output


def test_exit_statuses_usage_2_runtime_1(tmp_path, small_data):
    one_line(run("diagnose", tmp_path / "nothere.zip", small_data), 2, "does not exist")
    bad = tmp_path / "bad.zip"
    bad.write_text("nope")
    one_line(run("diagnose", bad, small_data), 1, "not a quadfdd model")


@pytest.mark.parametrize("command", ["fleet", "evaluate"])
@pytest.mark.parametrize("address", ["bogus", "tcp://host", "host:0", "tcp://:8786"])
def test_a_scheduler_address_without_a_port_is_a_usage_error(tmp_path, command, address):
    """`--scheduler bogus` was a failed connection after the work began (status 1): it is a bad option value."""
    (tmp_path / "x.ulg").write_bytes(b"")
    args = [tmp_path / "x.ulg"] if command == "fleet" else []
    out = run(command, *args, "--scheduler", address)
    assert out.exit_code == 2 and "--scheduler" in out.output and "tcp://HOST:PORT" in out.output, out.output


def test_a_scheduler_address_with_its_port_passes_the_check():
    from quadfdd.cli.values import scheduler_address

    for ok in (None, "local", "tcp://10.0.0.2:8786", "127.0.0.1:8786", "tls://sched.example:8786", "inproc://x/1/2"):
        assert scheduler_address(None, None, ok) == ok
