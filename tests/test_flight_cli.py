"""`quadfdd log`, `quadfdd fleet`, `quadfdd live` through the command line: output, report, JSON,
one clear line on bad input, a live MAVLink stream fed from packed messages."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

import flight_sim as fs
from cli_invoke import run
from quadfdd.cli import main
from result_schema import valid

pytest.importorskip("pyulog")

FAULT_AT = 30.0


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli_logs")
    return {"faulty": fs.write_hover_ulog(d / "faulty.ulg", 11, fault_at=FAULT_AT),
            "healthy": fs.write_hover_ulog(d / "healthy.ulg", 12)}


@pytest.fixture(scope="module")
def model_path(logs, tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "model.zip"
    out = CliRunner().invoke(main, ["log", str(logs["faulty"]), "--train", str(logs["healthy"]), "--save", str(path)])
    assert out.exit_code == 0, out.output
    return path


def assert_one_line_error(out, *fragments, code=1):
    """One line on stderr; exit status 1 for a bad file or stream, 2 for a bad command line."""
    assert out.exit_code == code, out.output
    assert out.output.startswith("Error: ") and out.output.count("\n") == 1, out.output
    assert "Traceback" not in out.output
    for f in fragments:
        assert f in out.output, out.output


def test_log_json_and_report(tmp_path, logs):
    out = run("log", logs["faulty"], "--json", "--report", tmp_path / "rep")
    assert out.exit_code == 0, out.output
    scores = valid(out.stdout)["logs"]
    s = scores[0]
    assert s["source"] == "faulty.ulg" and s["onset_s"] == pytest.approx(FAULT_AT)
    assert s["detected_after_onset"] and 0 <= s["delay_s"] < 0.5 and 1 in s["components_after_onset"]
    assert s["train"].startswith("the first 10 s")
    html = (tmp_path / "rep" / "index.html").read_text()
    assert "faulty.ulg" in html and "log0_faulty.png" in html
    assert (tmp_path / "rep" / "log0_faulty.png").stat().st_size > 1000
    assert valid(tmp_path / "rep" / "scores.json")["logs"][0] == s


def test_log_text_with_a_saved_model(logs, model_path):
    out = run("log", logs["faulty"], "--model", model_path)
    assert out.exit_code == 0, out.output
    assert "faulty.ulg: fault in channel(s)" in out.output
    assert "trained on the healthy log(s) healthy.ulg" in out.output
    assert "fault onset 30.000 s: detected" in out.output and "share of samples alarmed before it" in out.output
    assert "note: rotor speeds are estimated" in out.output


@pytest.mark.parametrize("case", ["truncated", "corrupt", "no_attitude", "unarmed", "missing"])
def test_log_bad_input_is_one_clear_line(tmp_path, logs, case):
    path = tmp_path / f"{case}.ulg"
    if case == "truncated":
        path.write_bytes(logs["healthy"].read_bytes()[:200])
        fragments = ["truncated.ulg"]
    elif case == "corrupt":
        path.write_bytes(b"ULog\x01\x12\x35\x01" + bytes(range(256)) * 20)
        fragments = ["corrupt.ulg"]
    elif case == "no_attitude":
        fs.write_hover_ulog(path, 13, duration=12, attitude=False)
        fragments = ["vehicle_attitude"]
    elif case == "unarmed":
        fs.write_hover_ulog(path, 14, duration=12, armed=False)
        fragments = ["unarmed.ulg", "no analysable segment", "never armed"]
    else:
        fragments = ["log file not found", "missing.ulg"]
    assert_one_line_error(run("log", path), *fragments, code=2 if case == "missing" else 1)


def test_log_option_errors(logs, model_path):
    assert_one_line_error(run("log", logs["faulty"], "--save", "x.zip"), "--save needs --train", code=2)
    assert_one_line_error(run("log", logs["faulty"], "--model", model_path, "--train", logs["healthy"]),
                          "either --model or --train", code=2)


def test_slow_detection_option(tmp_path, logs):
    """--slow-s sets the slow window (saved with the model); 0 turns it off; a negative window is refused."""
    from quadfdd.flight.model import FlightFDD

    for value, expect in (("0", None), ("2.5", 2.5)):
        path = tmp_path / f"m{value}.zip"
        out = run("log", logs["faulty"], "--train", logs["healthy"], "--slow-s", value, "--save", path)
        assert out.exit_code == 0, out.output
        assert FlightFDD.load(path).alarm.slow_s == expect
    out = run("log", logs["faulty"], "--slow-s", "-1")
    assert out.exit_code == 2 and "Invalid value for '--slow-s'" in out.output and "Traceback" not in out.output


def test_fleet_table_serial(logs, model_path):
    folder = logs["faulty"].parent
    out = run("fleet", folder / "*.ulg", "--model", model_path, "--serial")
    assert out.exit_code == 0, out.output
    lines = out.stdout.splitlines()
    assert lines[0].split()[:4] == ["log", "verdict", "motors", "first"] and max(map(len, lines)) <= 100
    assert lines[1].startswith("faulty.ulg") and lines[2].startswith("healthy.ulg")
    assert "2 scored, 0 not scored (serial)" in out.stdout
    wide = run("fleet", folder / "*.ulg", "--model", model_path, "--serial", "--wide").stdout.splitlines()
    assert "over detection limit" in wide[0] and wide[1].split()[0] == "faulty.ulg"


def test_fleet_json_on_dask_equals_serial(logs, model_path):
    pytest.importorskip("distributed")
    folder = logs["faulty"].parent
    serial = json.loads(run("fleet", folder / "*.ulg", "--model", model_path, "--serial", "--json").stdout)
    dask = run("fleet", folder / "*.ulg", "--model", model_path, "--json", "--scheduler", "local", "--workers", "1")
    assert dask.exit_code == 0, dask.output
    dask = json.loads(dask.stdout)
    assert dask["executor"] == "Dask cluster of 1 worker" and serial["executor"] == "serial"
    assert dask["logs"] == valid(serial)["logs"]


@pytest.fixture
def fleet_folder(tmp_path, logs):
    """The two logs and a third one whose scoring fails with an exception that is not the project's."""
    import shutil

    for name in ("faulty", "healthy"):
        shutil.copy(logs[name], tmp_path / logs[name].name)
    (tmp_path / "broken.ulg").write_bytes(logs["healthy"].read_bytes())
    return tmp_path


def fail_on(monkeypatch, names, exc):
    import functools

    from quadfdd.flight import model as flight

    real = flight.diagnose_log

    @functools.wraps(real)  # its signature too: the command line reads its defaults from it
    def diagnose_log(path, *args, **kwargs):
        if Path(path).name in names:
            raise exc
        return real(path, *args, **kwargs)

    monkeypatch.setattr(flight, "diagnose_log", diagnose_log)


def test_fleet_goes_on_after_a_log_that_raises_anything(fleet_folder, model_path, monkeypatch):
    fail_on(monkeypatch, {"broken.ulg"}, ValueError("cannot reshape array\nsecond line of numpy noise"))
    out = run("fleet", fleet_folder / "*.ulg", "--model", model_path, "--serial")
    assert out.exit_code == 1, out.output
    assert "Traceback" not in out.output
    lines = out.stdout.splitlines()
    assert lines[1].startswith("faulty.ulg") and lines[2].startswith("healthy.ulg")
    assert "not scored: broken.ulg: ValueError: cannot reshape array" in lines
    assert "2 scored, 1 not scored (serial)" in out.stdout
    assert out.stderr.strip().splitlines()[-1] == "Error: 1 of 3 log(s) not scored"
    js = run("fleet", fleet_folder / "*.ulg", "--model", model_path, "--serial", "--json")
    assert js.exit_code == 1
    result = valid(js.stdout)
    assert len(result["logs"]) == 2
    assert [e["reason"] for e in result["errors"]] == ["broken.ulg: ValueError: cannot reshape array"]
    assert result["errors"][0]["source"] == "broken.ulg"


def test_fleet_with_nothing_scored_fails(fleet_folder, model_path, monkeypatch):
    fail_on(monkeypatch, {"broken.ulg", "faulty.ulg", "healthy.ulg"}, KeyError("setpoint"))
    out = run("fleet", fleet_folder / "*.ulg", "--model", model_path, "--serial")
    assert out.exit_code == 1, out.output
    assert "0 scored, 3 not scored (serial)" in out.stdout
    assert "not scored: faulty.ulg: KeyError: 'setpoint'" in out.stdout


def test_names_with_brackets_are_files_and_a_log_given_twice_is_scored_once(tmp_path, logs, monkeypatch):
    import shutil

    bracketed = tmp_path / "healthy[1].ulg"  # as a glob, [1] would match only 'healthy1.ulg'
    shutil.copy(logs["healthy"], bracketed)
    trained = run("log", logs["faulty"], "--train", bracketed, "--json")
    assert trained.exit_code == 0, trained.output
    assert json.loads(trained.stdout)["logs"][0]["train"].endswith("healthy[1].ulg")
    fleet = run("fleet", bracketed, "--serial", "--json", "--train-seconds", "20")
    assert fleet.exit_code == 0, fleet.output
    assert [s["source"] for s in valid(fleet.stdout)["logs"]] == ["healthy[1].ulg"]
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(b"not a log")
    monkeypatch.chdir(tmp_path)
    twice = run("log", "bad.ulg", "bad.ulg", "./bad.ulg")
    assert_one_line_error(twice, "bad.ulg")  # one log: its own error, not "1 of 2 not scored"


def test_a_file_name_that_is_not_utf8_in_a_report(tmp_path, logs):
    import os

    name = os.path.join(os.fsencode(tmp_path), b"fa\xffulty.ulg")
    with open(name, "wb") as f:
        f.write(logs["faulty"].read_bytes())
    out = run("log", os.fsdecode(name), "--report", tmp_path / "rep")
    assert out.exit_code == 0, out.output
    html = (tmp_path / "rep" / "index.html").read_text(encoding="utf-8")
    assert "fa\\xffulty.ulg" in html


def test_fleet_glob_matching_nothing(tmp_path):
    assert_one_line_error(run("fleet", tmp_path / "*.ulg", "--serial"), "no flight log matches", code=2)


def test_fleet_bad_scheduler(logs):
    assert_one_line_error(run("fleet", logs["faulty"], "--scheduler", "tcp://127.0.0.1:1", "--serial"),
                          "either --scheduler or --serial", code=2)


# ------------------------------------------------------------------------------------ live
# The stream is fed from packed messages through pymavlink's parser (tests/mavlink_replay.py), so
# that what is scored never depends on UDP delivery or the machine's load.
def free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_live_prints_alarm_and_verdict(model_path, monkeypatch):
    pytest.importorskip("pymavlink")
    from mavlink_replay import replay

    rounds = fs.mavlink_rounds(21, duration=8.0, fault_at=5.0)
    replay(monkeypatch, [m for msgs in rounds for m in msgs])
    out = run("live", "udpin:127.0.0.1:14550", "--model", model_path, "--timeout", "0.2", "--json")
    assert out.exit_code == 0, out.output
    events = [json.loads(line) for line in out.stdout.splitlines()]
    summary = events[-1]
    assert summary["kind"] == "summary" and summary["samples"] == len(rounds) and summary["skipped"] == 0
    alarms = [e for e in events if e["kind"] == "alarm" and e["stage"] == "detection"]
    late = [e for e in alarms if e["t"] >= 4.9]  # stream time starts at the first ATTITUDE (t = 0 there)
    assert late and late[0]["t"] < 5.5, events
    verdicts = [e for e in events if e["kind"] == "verdict" and e["t"] >= 4.9]
    assert verdicts and verdicts[0]["components"][0] == 1


def test_live_text_and_max_samples(model_path, monkeypatch):
    pytest.importorskip("pymavlink")
    from mavlink_replay import replay

    replay(monkeypatch, [m for msgs in fs.mavlink_rounds(22, duration=6.0) for m in msgs])
    out = run("live", "udpin:127.0.0.1:14550", "--model", model_path, "--max-samples", 250, "--timeout", "0.2")
    assert out.exit_code == 0, out.output
    # the first skip_start (2 s) and the hover hold (1 s) of an airborne stream are not scored
    last = out.stdout.strip().splitlines()[-1]
    assert last.startswith("250 samples, ") and "verdict: no fault" in last, last


def test_live_skips_nan_and_inf_samples(model_path, monkeypatch):
    pytest.importorskip("pymavlink")
    from pymavlink.dialects.v20 import ardupilotmega as ml

    from mavlink_replay import replay

    rounds = fs.mavlink_rounds(23, duration=5.0)
    bad = [m for m in rounds[20] if m.get_type() == "ATTITUDE"][0]
    nan_yaw = ml.MAVLink_attitude_message(bad.time_boot_ms + 1, bad.roll, bad.pitch, float("nan"),
                                          bad.rollspeed, bad.pitchspeed, bad.yawspeed)
    inf_rate = ml.MAVLink_attitude_message(bad.time_boot_ms + 2, bad.roll, bad.pitch, bad.yaw,
                                           float("inf"), bad.pitchspeed, bad.yawspeed)
    messages = [m for msgs in rounds[:21] for m in msgs] + [nan_yaw, inf_rate] + [m for msgs in rounds[21:] for m in msgs]
    replay(monkeypatch, messages)
    out = run("live", "udpin:127.0.0.1:14550", "--model", model_path, "--timeout", "0.2", "--json")
    assert out.exit_code == 0, out.output
    summary = json.loads(out.stdout.splitlines()[-1])
    # the first 3 s of an airborne stream settle (skip_start 2 s, the hover hold 1 s): scored after them
    assert summary["samples"] == len(rounds) and 0 < summary["scored"] < len(rounds) and summary["skipped"] == 2
    assert summary["counts"]["settling"] + summary["scored"] == len(rounds)
    text = run("live", "udpin:127.0.0.1:14550", "--model", model_path, "--timeout", "0.2")
    assert "2 message(s) or sample(s) with NaN/inf values skipped" in text.stdout
    assert "0 alarm(s); verdict: no fault" in text.stdout  # healthy: no alarm after the NaN


def test_live_silence_and_bad_model(tmp_path, model_path):
    pytest.importorskip("pymavlink")
    out = run("live", f"udpin:127.0.0.1:{free_udp_port()}", "--model", model_path, "--timeout", "0.3")
    assert out.exit_code == 1 and out.stdout == "" and "Traceback" not in out.output
    lines = out.stderr.splitlines()  # "listening on ..." then the error
    assert lines[0].startswith("listening on") and lines[-1].startswith("Error: no MAVLink message arrived")
    assert len(lines) == 2
    bad = tmp_path / "bad.zip"
    bad.write_text("nope")
    assert_one_line_error(run("live", "udpin:127.0.0.1:1", "--model", bad), "not a quadfdd model")
