"""`quadfdd logs-info`: output on a readable log, one clear line on a bad one."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

import synthetic_logs as syn
from quadfdd.cli import main

pytest.importorskip("pyulog")


def test_logs_info_text_and_json(tmp_path):
    path = syn.write_ulog(tmp_path / "flight.ulg")
    out = CliRunner().invoke(main, ["logs-info", str(path)])
    assert out.exit_code == 0, out.output
    assert "flight.ulg (ulog): 10.0 s" in out.output and "50 Hz" in out.output
    assert "estimated: Omega1, Omega2, Omega3, Omega4" in out.output
    # armed from 1 s, airborne from 2 s, 2 s skipped: 4.0..10.0 s
    assert "segment: 4.00..10.00 s" in out.output
    out = CliRunner().invoke(main, ["logs-info", "--json", "--skip-start", "3", str(path)])
    report = json.loads(out.output)["logs"][0]
    assert report["segments"][0]["start_s"] == pytest.approx(5.0)
    assert report["meta"]["fault_onset"] == pytest.approx(syn.FAULT_AT)


def test_logs_info_explains_a_missing_segment(tmp_path):
    path = syn.write_ulog(tmp_path / "ground.ulg", armed=False)
    out = CliRunner().invoke(main, ["logs-info", str(path)])
    assert out.exit_code == 0
    assert "segment: none (no analysable segment: the vehicle is never armed" in out.output
    # a command line user has no armed=False to pass: the message says what it means, and where that knob is
    assert "holds no flight" in out.output and "pass armed=False" not in out.output


@pytest.mark.parametrize("content", [b"", b"not a log at all, just text\n" * 50])
def test_logs_info_bad_file_is_one_line_without_traceback(tmp_path, content):
    path = tmp_path / "bad.ulg"
    path.write_bytes(content)
    out = CliRunner().invoke(main, ["logs-info", str(path)])
    assert out.exit_code == 1
    assert out.output.startswith("Error: bad.ulg") and out.output.count("\n") == 1
    assert "Traceback" not in out.output


def test_corrupt_dataflash_prints_one_line_in_a_real_process(tmp_path):
    """pymavlink's C indexer printf()s a line per bad byte past sys.stdout: the user must see one line."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    import numpy as np

    pytest.importorskip("pymavlink")
    path = tmp_path / "garbage.bin"
    path.write_bytes(b"\xa3\x95\x80" + np.random.default_rng(2).bytes(5000))
    src = Path(__file__).resolve().parents[1] / "src"
    env = {**os.environ, "PYTHONPATH": str(src)}
    proc = subprocess.run([sys.executable, "-m", "quadfdd", "logs-info", str(path)], capture_output=True,
                          text=True, env=env, timeout=60)
    assert proc.returncode == 1
    assert proc.stdout == ""
    assert proc.stderr.startswith("Error: garbage.bin") and proc.stderr.count("\n") == 1, proc.stderr[:300]


def test_logs_info_on_a_tlog_with_attitude_target(tmp_path):
    path = syn.write_tlog(tmp_path / "target.tlog", setpoint=True)
    out = CliRunner().invoke(main, ["logs-info", "--json", str(path)])
    assert out.exit_code == 0, out.output  # was KeyError: 'setpoint'
    assert json.loads(out.output)["logs"][0]["meta"]["topics_used"]["setpoint"] == "ATTITUDE_TARGET"


def test_logs_info_never_shows_more_steady_time_than_the_segment_lasts():
    """Steady time counts samples x period, one period more than stop - start when every sample is steady:
    on a fully steady segment (hover_good_prop_1: 675 samples at 10 Hz over 67.4 s) it is shown as the
    segment's length, not 67.5 s of steady flight in a 67.4 s segment."""
    import re

    from shared_data import DATA

    log = DATA / "ardupilot_cutprop" / "hover_good_prop_1.BIN"
    if not log.is_file():
        pytest.skip("../shared/data/ardupilot_cutprop is absent")
    pytest.importorskip("pymavlink")
    out = CliRunner().invoke(main, ["logs-info", str(log)])
    segment = json.loads(CliRunner().invoke(main, ["logs-info", "--json", str(log)]).stdout)["logs"][0]["segments"][0]
    assert segment["steady_s"] > segment["duration_s"]  # the case: the counted time exceeds the span
    line = next(x for x in out.output.splitlines() if x.startswith("segment:"))
    length, steady = (float(v) for v in re.search(r"\(([\d.]+) s, ([\d.]+) s steady", line).groups())
    assert steady == length == round(segment["duration_s"], 1)


def test_logs_info_of_several_logs_describes_the_readable_ones_and_lists_the_others(tmp_path):
    """As `log`: one log that cannot be read (empty, missing) costs the others nothing; exit 1 after them."""
    from result_schema import valid

    good = syn.write_ulog(tmp_path / "flight.ulg")
    (tmp_path / "empty.bin").write_bytes(b"")
    files = [str(tmp_path / "empty.bin"), str(good), str(tmp_path / "missing.ulg")]
    out = CliRunner().invoke(main, ["logs-info", *files])
    assert out.exit_code == 1, out.output
    assert "flight.ulg (ulog): 10.0 s" in out.output and "segment: 4.00..10.00 s" in out.output
    assert "not read: empty.bin is empty" in out.output and "not read: log file not found" in out.output
    assert out.output.rstrip().endswith("Error: 2 of 3 log(s) could not be read")
    out = CliRunner().invoke(main, ["logs-info", "--json", *files])
    assert out.exit_code == 1
    doc = valid(out.output.splitlines()[0])
    assert [r["meta"]["source"] for r in doc["logs"]] == ["flight.ulg"]
    assert [e["source"] for e in doc["errors"]] == ["empty.bin", "missing.ulg"]
