"""The command line as a new user meets it: export a log as a dataset, a model handed to the wrong command,
one short log among several, progress on a terminal only, -q and -v."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import flight_sim as fs
from cli_invoke import one_line, run
from quadfdd.core import progress
from quadfdd.data.dataset import read_frame
from result_schema import valid

pytest.importorskip("pyulog")


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("front_logs")
    return {"faulty": fs.write_hover_ulog(d / "faulty.ulg", 11, fault_at=30.0),
            "healthy": fs.write_hover_ulog(d / "healthy.ulg", 12),
            "short": fs.write_hover_ulog(d / "short.ulg", 13, duration=8.7)}


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_export_writes_the_log_in_the_dataset_schema(tmp_path, logs, suffix):
    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    from quadfdd.logs.read import read_log

    out = run("export", logs["faulty"], "--out", tmp_path / f"d{suffix}", "--run", 7)
    assert out.exit_code == 0, out.output
    assert out.stdout.startswith(f"wrote d{suffix}: faulty.ulg as run 7, all ")
    data = read_frame(tmp_path / f"d{suffix}", required=("run", "t", "psi", "V1"))
    read = read_log(logs["faulty"])
    log = read.frame
    assert (data["run"] == 7).all() and len(data) == len(log)
    # rotor speeds the reader estimated from the commands are not data: not written
    assert "Omega2" in read.meta["estimated"] and "Omega2" not in data.columns
    assert "rotor speeds Omega1..Omega4 not written" in out.stdout
    # the numbers are the reader's, not re-derived: same columns, same values
    for c in ("t", "psi", "q", "V3", "battery_v"):
        np.testing.assert_allclose(data[c].to_numpy(), log[c].to_numpy(), rtol=1e-12, atol=0)
    assert data["fault_onset"].iloc[0] == pytest.approx(30.0)
    assert set(data["fault"]) == {"healthy", "motor_loe"}


def test_export_airborne_keeps_the_best_segment(tmp_path, logs):
    out = run("export", logs["healthy"], "--out", tmp_path / "a.csv", "--airborne", "--skip-start", 3)
    assert out.exit_code == 0, out.output
    data = pd.read_csv(tmp_path / "a.csv")
    assert data["t"].min() >= 3.0 - 1e-9 and "steady" in data.columns


def test_export_errors_name_the_file(tmp_path, logs):
    out = run("export", logs["short"], "--out", tmp_path / "s.csv", "--airborne", "--min-duration", 30)
    assert out.exit_code == 1 and out.output.startswith("Error: short.ulg: "), out.output
    out = run("export", logs["short"], "--out", tmp_path / "s.txt")
    assert out.exit_code == 2 and "s.txt" in out.output and ".csv" in out.output


def test_an_existing_dataset_or_tlog_is_replaced_only_with_force(tmp_path, logs):
    """export, replay's .tlog and simulate: nothing tells a previous output from the user's own file."""
    pytest.importorskip("pymavlink")
    mine = tmp_path / "mine.csv"
    mine.write_text("run,t\n0,0\n")
    one_line(run("export", logs["healthy"], "--out", mine), 2, "--out", "exists", "--force")
    one_line(run("simulate", "--healthy-runs", 1, "--runs", 0, "--samples", 20, "--out", mine), 2, "exists", "--force")
    assert mine.read_text() == "run,t\n0,0\n"
    assert run("export", logs["healthy"], "--out", mine, "--force").exit_code == 0
    assert len(pd.read_csv(mine)) > 100
    recorded = tmp_path / "flight.tlog"
    recorded.write_bytes(b"a ground station's recording")
    one_line(run("replay", logs["healthy"], recorded), 2, "URL", "exists", "--force")
    assert recorded.read_bytes() == b"a ground station's recording"
    assert run("replay", logs["healthy"], recorded, "--force").exit_code == 0
    assert recorded.stat().st_size > 1000


def test_a_stream_url_that_is_no_link_file_or_device_is_one_line(tmp_path, logs):
    """Any other name pymavlink opens as a serial port, failing deep inside ('No module named serial')."""
    import importlib.util

    (tmp_path / "folder").mkdir()
    (tmp_path / "empty.tlog").write_bytes(b"")
    model = tmp_path / "m.zip"  # the URL is checked first: the model is never read
    one_line(run("live", tmp_path / "nosuch.tlog", "--model", model), 2, "no such file or device", "udpin:HOST:PORT")
    one_line(run("live", tmp_path / "folder", "--model", model), 2, "is a folder", "recorded .tlog")
    one_line(run("live", tmp_path / "empty.tlog", "--model", model), 1, "empty.tlog is empty")
    one_line(run("replay", logs["healthy"], tmp_path / "out.txt"), 2, "no such file or device", ".tlog file to write")
    one_line(run("replay", logs["healthy"], tmp_path / "folder"), 2, "is a folder")
    if importlib.util.find_spec("serial") is None:  # a device is a serial port: the missing package is named
        one_line(run("live", "/dev/null", "--model", model), 1, "pip install pyserial")


def test_a_model_handed_to_the_other_command_names_its_command(tmp_path, logs):
    flight_model = tmp_path / "flight.zip"
    out = run("log", logs["faulty"], "--train", logs["healthy"], "--save", flight_model)
    assert out.exit_code == 0, out.output
    run("export", logs["healthy"], "--out", tmp_path / "h.csv")
    out = run("diagnose", flight_model, tmp_path / "h.csv")
    assert out.exit_code == 1 and "flight-log model" in out.output and "'quadfdd log --model'" in out.output


def test_a_fitting_option_beside_a_saved_model_is_refused_not_ignored(tmp_path, logs):
    """The saved model keeps the budget, persistence, rate and segment it was fitted with: asking for others
    beside --model used to be silently ignored (a 0.5 budget scored at the model's 0.01)."""
    model = tmp_path / "m.zip"
    assert run("log", logs["faulty"], "--train", logs["healthy"], "--save", model).exit_code == 0
    one_line(run("log", logs["faulty"], "--model", model, "--false-alarm-rate", "0.5", "--persistence-s", "1"), 2,
             "--persistence-s, --false-alarm-rate set how a model is fitted", "--train HEALTHY")
    one_line(run("fleet", logs["faulty"], "--model", model, "--rate", "20", "--serial"), 2, "--rate sets how")
    one_line(run("log", logs["faulty"], "--model", model, "--min-throttle", "0.3"), 2, "--min-throttle sets how")
    assert run("log", logs["faulty"], "--model", model, "--json", "-q").exit_code == 0  # the scoring options stay


def test_one_flight_named_twice_trains_once_and_a_scored_training_log_is_said(tmp_path, logs, monkeypatch):
    """Two spellings of one healthy flight are one flight (two would read as two flights that agree exactly,
    with no flight-to-flight spread); a log scored by a model trained on it gets a note."""
    monkeypatch.chdir(logs["healthy"].parent)
    out = run("log", logs["faulty"], "--train", "healthy.ulg", "--train", logs["healthy"], "--json")
    assert out.exit_code == 0, out.output
    assert valid(out.stdout)["logs"][0]["train"].count("healthy.ulg") == 1
    out = run("log", logs["faulty"], "--train", "healthy.ulg", "-q")
    assert "also a --train log" not in out.output
    out = run("log", "healthy.ulg", "--train", logs["healthy"], "-q")
    assert out.exit_code == 0 and "note: healthy.ulg is also a --train log: its verdict scores the flight the " \
        "model was fitted on" in out.stderr


def test_fleet_on_a_folder_scores_every_log_under_it(logs):
    """A folder is what a user has (a ground station's log folder): it used to read as 'no flight log matches'."""
    out = run("fleet", logs["faulty"].parent, "--serial", "--json", "-q")
    doc = valid(out.stdout)
    scored, failed = ({e["source"] for e in doc[k]} for k in ("logs", "errors"))
    assert scored | failed == {"faulty.ulg", "healthy.ulg", "short.ulg"} and "faulty.ulg" in scored


def test_one_short_log_does_not_stop_the_others(tmp_path, logs):
    out = run("log", logs["short"], logs["faulty"], "--json", "--report", tmp_path / "rep")
    assert out.exit_code == 1
    doc = valid(out.stdout)  # every log given: the scored under "logs", the others under "errors"
    assert [s["source"] for s in doc["logs"]] == ["faulty.ulg"]
    assert [e["source"] for e in doc["errors"]] == ["short.ulg"] and "short.ulg" in doc["errors"][0]["reason"]
    assert valid(tmp_path / "rep" / "scores.json")["errors"] == doc["errors"]
    assert "Error: 1 of 2 log(s) not scored" in out.stderr
    page = (tmp_path / "rep" / "index.html").read_text()
    assert "short.ulg" in page and "Logs not scored" in page
    out = run("log", logs["short"], logs["faulty"])
    assert out.exit_code == 1 and "not scored: short.ulg: " in out.stdout


def test_a_single_failing_log_is_one_line_naming_it(logs):
    out = run("log", logs["short"])
    assert out.exit_code == 1 and out.output.startswith("Error: short.ulg: ") and out.output.count("\n") == 1
    assert "lasts 6.7 s" in out.output and "(--train-seconds)" in out.output and "(--train)" in out.output


def test_progress_shows_on_a_terminal_only_and_never_with_quiet(monkeypatch, capsys):
    monkeypatch.setattr(progress.sys.stderr, "isatty", lambda: True, raising=False)
    progress.step("simulating")
    assert capsys.readouterr().err == "simulating ...\n"
    token = progress._LEVEL.set(progress.QUIET)
    try:
        progress.step("simulating")
        with progress.bar(3, "x") as update:
            update(1)
    finally:
        progress._LEVEL.reset(token)
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(progress.sys.stderr, "isatty", lambda: False, raising=False)
    progress.step("simulating")
    assert capsys.readouterr().err == ""


def test_verbose_prints_the_evidence_and_quiet_with_verbose_is_refused(logs):
    plain = run("log", logs["faulty"])
    loud = run("log", logs["faulty"], "-v")
    assert plain.exit_code == loud.exit_code == 0
    extra = [line for line in loud.stdout.splitlines() if line not in plain.stdout.splitlines()]
    assert extra and all(line.startswith("  ") for line in extra)
    assert any("fine:" in line or "coarse" in line for line in extra)
    out = run("log", logs["faulty"], "-v", "-q")
    assert out.exit_code == 2 and "not both" in out.output


def test_a_dataset_without_a_run_column_is_said_to_be_one_run(tmp_path, logs):
    run("export", logs["healthy"], "--out", tmp_path / "h.csv")
    pd.read_csv(tmp_path / "h.csv").drop(columns="run").to_csv(tmp_path / "norun.csv", index=False)
    out = run("fit", tmp_path / "norun.csv", "--out", tmp_path / "m.zip", "--fine", "paper")
    assert "norun.csv has no 'run' column: all its 2001 rows are taken as one run" in out.stderr


def test_every_json_document_has_one_shape():
    """An object with quadfdd_version and command, a list under a named key, strict JSON on one line."""

    from quadfdd import __version__
    from quadfdd.core.jsonutil import dumps

    doc = json.loads(dumps("diagnose", [{"x": float("nan")}], key="runs"))
    assert doc == {"quadfdd_version": __version__, "command": "diagnose", "runs": [{"x": None}], "errors": []}
    doc = json.loads(dumps("evaluate", {"results": [1], "command": "overridden?"}, errors=[{"source": "a"}]))
    assert doc["command"] == "evaluate" and doc["results"] == [1] and doc["errors"] == [{"source": "a"}]
    assert "\n" not in dumps("tep", {"a": 1})


def test_fitted_objects_keep_the_estimator_contract():
    """get_params / set_params from the constructor; PCAMonitor's outlier-detector scores agree with its alarms."""
    import numpy as np
    import pytest

    from quadfdd.core.errors import QuadfddError
    from quadfdd.flight.model import FlightFDD
    from quadfdd.model.effectiveness import EffectivenessModel
    from quadfdd.model.hybrid.hybrid_model import HybridModel
    from quadfdd.monitoring import PCAMonitor
    from quadfdd.monitoring.trajectory import TrajectoryCentering
    from quadfdd.runs.pipeline import DoubleGranularityFDD
    from quadfdd.vehicle.airframe import quad_x

    for obj in (DoubleGranularityFDD(), FlightFDD(), HybridModel(), TrajectoryCentering(),
                EffectivenessModel(quad_x())):
        params = obj.get_params(deep=False)
        assert params and type(obj)(**params).get_params(deep=False) == params
        with pytest.raises(QuadfddError, match="unknown"):
            obj.set_params(no_such_parameter=1)
    fdd = DoubleGranularityFDD().set_params(calibrator__false_alarm_rate=0.05, centering="global")
    assert fdd.calibrator.false_alarm_rate == 0.05 and fdd.centering == "global"
    assert fdd.get_params()["calibrator__false_alarm_rate"] == 0.05
    with pytest.raises(QuadfddError, match="unknown Calibrator parameter 'rate'"):
        fdd.set_params(calibrator__rate=0.05)

    rng = np.random.default_rng(3)
    x = rng.normal(size=(500, 4)) @ rng.normal(size=(4, 4))
    mon = PCAMonitor(n_components=2).fit(x)
    test = np.vstack([x[:50], x[:50] * 6])
    al = mon.alarms(test)["any"].to_numpy()
    np.testing.assert_array_equal(mon.decision_function(test) < 0, al)
    np.testing.assert_allclose(mon.decision_function(test), mon.score_samples(test) + 1)
