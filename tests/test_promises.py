"""The README's promises about errors, kept: usage errors in one line, a special file as a model named
for what it is, a stream that sends nothing usable a failure (status 1), an output folder that cannot be
written refused before the input is read."""

from __future__ import annotations

import json
import os
import threading

import pytest

from cli_invoke import one_line, run


@pytest.mark.parametrize("args, fragment", [
    (["log", "--no-such-option", "x.ulg"], "No such option '--no-such-option'"),
    (["simulate", "--samples", "abc"], "'abc' is not a valid integer"),
    (["no-such-command"], "No such command"),
    (["log"], "Missing argument"),
    (["fit", "a.csv", "--limits", "none-such"], "--limits"),
])
def test_click_usage_errors_are_one_line_and_2(args, fragment):
    out = run(*args)
    one_line(out, 2, fragment, "--help")  # and where to look


def test_the_help_pages_stay_whole():
    out = run("log", "--help")
    assert out.exit_code == 0 and out.output.startswith("Usage:") and out.output.count("\n") > 10


def test_a_special_file_as_the_model_is_named_for_what_it_is(tmp_path):
    one_line(run("log", tmp_path / "x.ulg", "--model", "/dev/zero"), 2, "/dev/zero is a device node")
    fifo = tmp_path / "m.zip"
    os.mkfifo(fifo)
    done = {}
    worker = threading.Thread(target=lambda: done.setdefault("out", run("diagnose", fifo, tmp_path / "d.csv")))
    worker.start()
    worker.join(120)  # opening a FIFO would wait for a writer forever: it must not be opened at all
    assert not worker.is_alive(), "a FIFO as the model was opened"
    one_line(done["out"], 2, "is a FIFO (named pipe), not a model file")
    one_line(run("log", tmp_path / "x.ulg", "--model", tmp_path / "none.zip"), 2, "does not exist")


def test_replay_to_a_folder_that_cannot_be_written_is_refused_before_the_log_is_read(tmp_path, monkeypatch):
    folder = tmp_path / "read-only"
    folder.mkdir()
    real_open = os.open

    def refusing_open(path, *args, **kwargs):  # as a read-only mount refuses (root writes despite chmod)
        if os.path.dirname(os.fspath(path)) == str(folder):
            raise OSError(30, "Read-only file system", str(path))
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", refusing_open)
    log = tmp_path / "not-even-a-log.ulg"
    log.write_bytes(b"the log is never read")
    one_line(run("replay", log, folder / "out.tlog"), 2, "cannot write in")


def test_live_on_a_stream_that_sends_nothing_usable_fails_after_its_summary(tmp_path, monkeypatch):
    pytest.importorskip("pymavlink")
    pytest.importorskip("pyulog")
    from pymavlink.dialects.v20 import ardupilotmega as ml

    import flight_sim as fs
    from mavlink_replay import replay

    healthy = fs.write_hover_ulog(tmp_path / "healthy.ulg", 31, duration=40.0)
    model = tmp_path / "m.zip"
    assert run("log", healthy, "--train", healthy, "--save", model).exit_code == 0
    beat = ml.MAVLink_heartbeat_message(2, 3, 129, 0, 4, 3)  # a vehicle that sends only its HEARTBEAT and
    attitude = [ml.MAVLink_attitude_message(1000 + 20 * k, 0, 0, 0, 0, 0, 0) for k in range(50)]  # ATTITUDE
    replay(monkeypatch, [beat, *attitude])
    out = run("live", "udpin:127.0.0.1:14550", "--model", model, "--timeout", "0.2", "--json")
    assert out.exit_code == 1, out.output
    summary = json.loads(out.stdout.splitlines()[-1])
    assert summary["kind"] == "summary" and summary["samples"] == 0 and "SERVO_OUTPUT_RAW" in summary["reason"]
    errors = [ln for ln in out.stderr.splitlines() if ln.startswith("Error:")]
    assert errors == [out.stderr.splitlines()[-1]] and "nothing usable" in errors[0]
