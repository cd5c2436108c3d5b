"""Control characters never reach the terminal: file names, a model's notes and log strings with ESC,
OSC 52, BEL, CR or a newline are printed escaped by every printer, and cannot forge an ``Error:`` line."""

from __future__ import annotations

import io
import json
import re
import sys

import pytest
from click.testing import CliRunner

import flight_sim as fs
from quadfdd.cli import main
from quadfdd.core.terminal import EscapingStream, escaped_output, printable, unescaped

pytest.importorskip("pyulog")

#: a clipboard write (OSC 52), a colour, a bell, a carriage return and a forged error line
HOSTILE = "x\x1b]52;c;ZWNobyBoaQ==\x07\x1b[31m\r\nError: forged\u202e"
RAW = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f\u202e]")  # anything but the newline that ends a line


def test_printable_escapes_every_control_and_nothing_else():
    assert printable("ordinary: é − × ² 10 %") == "ordinary: é − × ² 10 %"
    assert printable("a\x1bb\x07c\rd\ne\tf\x9bg\x7fh") == "a\\u001bb\\u0007c\\rd\\ne\\tf\\u009bg\\u007fh"
    assert printable("fa\udcffulty") == "fa\\xffulty"  # an undecodable byte of a file name
    assert printable("a\nb\x1b", keep="\n") == "a\nb\\u001b"
    doc = json.dumps({"name": "\x9b\x7f"}, ensure_ascii=False)
    assert json.loads(printable(doc)) == {"name": "\x9b\x7f"}  # the escapes are JSON's own


def test_a_strict_stream_keeps_only_the_newlines_that_end_a_write():
    raw = io.StringIO()
    strict = EscapingStream(raw, strict=True)
    strict.write("name\nError: forged\n")
    strict.write("\n")
    assert raw.getvalue() == "name\\nError: forged\n\n"
    loose = EscapingStream(io.StringIO())
    loose.write("help\n  text\x1b[2J\n")
    assert loose.raw.getvalue() == "help\n  text\\u001b[2J\n"
    assert unescaped(EscapingStream(loose)) is loose.raw
    with pytest.raises(TypeError):
        strict.write(b"bytes")


def test_escaped_output_restores_the_streams():
    before = sys.stdout, sys.stderr
    with escaped_output(strict=True):
        assert isinstance(sys.stdout, EscapingStream) and sys.stdout.strict
        with escaped_output():
            assert unescaped(sys.stdout) is before[0]
    assert (sys.stdout, sys.stderr) == before


@pytest.fixture(scope="module")
def hostile_logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    healthy = fs.write_hover_ulog(d / "healthy.ulg", 12)
    hostile = d / f"{HOSTILE}.ulg"
    hostile.write_bytes(fs.write_hover_ulog(d / "faulty.ulg", 11, fault_at=30.0).read_bytes())
    return healthy, hostile


def assert_clean(out, code=0):
    assert out.exit_code == code, out.output
    text = out.stdout + out.stderr
    assert not RAW.search(text), repr(text)
    lines = [ln for ln in text.splitlines() if ln.startswith("Error:")]
    assert lines == ([] if code == 0 else lines[:1]), text  # no forged error line
    return text


def test_log_and_logs_info_print_a_hostile_file_name_escaped(hostile_logs, tmp_path):
    healthy, hostile = hostile_logs
    runner = CliRunner()
    text = assert_clean(runner.invoke(main, ["logs-info", str(hostile)]))
    assert "x\\u001b]52;c;ZWNobyBoaQ==\\u0007" in text and "\\r\\nError: forged" in text
    model = tmp_path / "m.zip"
    text = assert_clean(runner.invoke(main, ["log", str(hostile), "--train", str(healthy), "--save", str(model)]))
    assert "\\nError: forged" in text
    doc = runner.invoke(main, ["log", str(hostile), "--model", str(model), "--json"])
    assert doc.exit_code == 0 and json.loads(doc.stdout)["logs"][0]["source"] == f"{HOSTILE}.ulg"
    bad = tmp_path / f"{HOSTILE}.bin"  # an error naming the file is one escaped line
    bad.write_bytes(b"not a log")
    assert_clean(runner.invoke(main, ["log", str(bad), "--model", str(model)]), code=1)


def test_a_file_name_that_is_not_utf8_is_valid_utf8_in_every_json_document(hostile_logs, tmp_path):
    """An undecodable byte of a file name (a lone surrogate in Python) came out of --json as the escape \\udcff,
    which decodes to no character a UTF-8 reader takes (re-encoding it fails): it is written \\xff, as on the
    terminal, in the logs read and in the errors."""
    import os

    healthy, _ = hostile_logs
    name = os.path.join(os.fsencode(tmp_path), b"fa\xffulty.ulg")
    with open(name, "wb") as f:
        f.write(healthy.read_bytes())
    bad = os.path.join(os.fsencode(tmp_path), b"b\xfead.ulg")
    with open(bad, "wb") as f:
        f.write(b"not a log")
    runner = CliRunner()
    for args in (["logs-info", os.fsdecode(name), os.fsdecode(bad), "--json"],
                 ["log", os.fsdecode(bad), os.fsdecode(bad) + "x", "--json"]):
        doc = runner.invoke(main, args)
        assert doc.exit_code == 1, doc.output
        text = json.dumps(json.loads(doc.stdout), ensure_ascii=False)
        text.encode("utf-8")  # a lone surrogate raises here
        assert "\\udc" not in doc.stdout and "b\\\\xfead.ulg" in doc.stdout, doc.stdout
    info = json.loads(runner.invoke(main, ["logs-info", os.fsdecode(name), "--json"]).stdout)
    assert info["logs"][0]["meta"]["source"] == "fa\\xffulty.ulg"


def test_a_model_whose_notes_hold_control_characters_prints_them_escaped(hostile_logs, tmp_path):
    from quadfdd.flight.model import FlightFDD

    healthy, hostile = hostile_logs
    model = tmp_path / "m.zip"
    assert CliRunner().invoke(main, ["log", str(healthy), "--train", str(healthy), "--save", str(model)]).exit_code == 0
    fdd = FlightFDD.load(model)
    fdd.notes_ = [*fdd.notes_, f"calibrated {HOSTILE}"]
    fdd.save(model)
    text = assert_clean(CliRunner().invoke(main, ["log", str(healthy), "--model", str(model)]))
    assert "calibrated x\\u001b]52" in text


def test_a_reader_that_closes_the_pipe_ends_the_output_not_the_command(tmp_path):
    """`quadfdd ... | head -1`: no error, status 0, and the files the command writes are still written. The
    pipe's reader is closed before the command starts, so its every write meets a closed pipe."""
    import os
    import subprocess

    log = fs.write_hover_ulog(tmp_path / "f.ulg", seed=3)
    read, write = os.pipe()
    os.close(read)
    try:
        proc = subprocess.run([sys.executable, "-m", "quadfdd", "log", str(log), "--train", str(log), "--save",
                               str(tmp_path / "m.zip")], stdout=write, stderr=subprocess.PIPE, cwd=tmp_path,
                              timeout=600)
    finally:
        os.close(write)
    err = proc.stderr.decode()
    assert proc.returncode == 0, err
    assert "Error" not in err and "BrokenPipe" not in err, err
    assert (tmp_path / "m.zip").is_file()


def test_text_from_inside_a_log_prints_escaped(tmp_path):
    """A topic name and a parameter name read from a ULog (no checksum) holding a clipboard write, a colour and a
    forged error line: every printer escapes them, and the JSON stays strict UTF-8."""
    from logfile_writers import ULogWriter

    hostile = "x\x1b[31m\x07\r\nError!"  # a ULog format's name holds no ':', ';' or space
    w = ULogWriter()
    w.info("sys_name", HOSTILE)
    w.param(f"P{hostile}", 1)
    topic = w.topic(f"t{hostile}", [("uint64_t", "timestamp"), ("float", "x")])
    for k in range(20):
        w.sample(topic, 1_000_000 + k * 10_000, 0.0)
    path = tmp_path / "hostile_inside.ulg"
    w.write(path)
    runner = CliRunner()
    # the topic named, escaped; an error is one line, its line breaks spaces (its first line alone cut the name)
    for args, code, shown in ((["logs-info", str(path)], 0, "tx\\u001b[31m\\u0007\\r\\nError!"),
                              (["log", str(path)], 1, "topics present: tx\\u001b[31m\\u0007 Error!")):
        text = assert_clean(runner.invoke(main, args), code=code)
        assert shown in text, text
    doc = runner.invoke(main, ["logs-info", str(path), "--json"])
    json.dumps(json.loads(doc.stdout), ensure_ascii=False).encode("utf-8")
