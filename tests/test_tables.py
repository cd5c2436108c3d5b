"""The one table printer: readable headers, within 100 columns unless --wide, every cell whole then."""

from __future__ import annotations

from click.testing import CliRunner

from quadfdd.cli import main
from quadfdd.cli.table import WIDTH, print_table


def _printed(capsys, *args, **kwargs) -> list[str]:
    print_table(*args, **kwargs)
    return capsys.readouterr().out.splitlines()


def test_a_wide_table_is_narrowed_to_fit_and_printed_whole_when_asked(capsys):
    rows = [{"method": "residual", "detection_and_a_long_header": "1.00 [0.99, 1.00] " * 6, "n": 3},
            {"method": "paper-physics", "detection_and_a_long_header": "x", "n": 12}]
    lines = _printed(capsys, rows, headers={"n": "runs"})
    assert max(map(len, lines)) <= WIDTH and lines[0].split()[-1] == "runs"
    assert "…" in lines[1] and lines[2].split() == ["paper-physics", "x", "12"]  # short cells untouched
    whole = _printed(capsys, rows, width=None)
    assert max(map(len, whole)) > WIDTH and ("1.00 [0.99, 1.00] " * 6).strip() in whole[1]


def test_the_first_column_names_the_row_and_is_cut_last(capsys):
    """Two logs cut to one prefix would read alike ('TestCase_1_10…'): the other columns give way first."""
    names = ["TestCase_1_1000000000.ulg", "TestCase_1_2000000000.ulg"]
    rows = [{"log": name, "verdict": "fault", "first rule": "loss of control", "first alarm (s)": "19.41",
             "onset (s)": "19.14", "delay (s)": "0.27", "scored (s)": "2.4-19.4"} for name in names]
    lines = _printed(capsys, rows)
    assert max(map(len, lines)) <= WIDTH and [line.split()[0] for line in lines[2:]] == names
    # headers wider than their cells break at a space rather than cut a cell: every cell whole
    assert lines[0].split()[:5] == ["log", "verdict", "first", "rule", "first"] and "alarm (s)" in lines[1]
    assert lines[1].index("alarm (s)") == lines[0].index("first", lines[0].index("rule"))
    assert all(cell in lines[2] for cell in ("loss of control", "19.41", "2.4-19.4"))
    squeezed = _printed(capsys, rows, width=40)  # no room even at the others' least: the first gives way too
    assert squeezed[2].split()[:2] == ["TestC…", "fault"]  # every column at its least, 6 characters


def test_evaluate_prints_readable_tables_within_100_columns():
    args = ["evaluate", "--seeds", "1", "--runs", "1", "--healthy-runs", "2", "--faults", "motor:2,B",
            "--severities", "1", "--methods", "residual,single-pca", "--serial"]
    narrow = CliRunner().invoke(main, args)
    assert narrow.exit_code == 0, narrow.output
    lines = narrow.stdout.splitlines()
    assert max(map(len, lines)) <= WIDTH and "_" not in lines[0]  # no snake_case headers
    assert lines[0].split()[:2] == ["method", "detection"] and "channel (chance)" in lines[0]
    classes = lines[lines.index("per fault class, severities pooled (residual; --wide: every method):") + 2:]
    assert [line.split()[0] for line in classes if line and not line.startswith("(")] == ["healthy", "motor:2", "B"]
    wide = CliRunner().invoke(main, [*args, "--wide"]).stdout
    assert "sample alarms" in wide.splitlines()[0] and "single-pca" in wide.split("per fault class")[1]
    assert "per fault class and severity:" in wide
