"""`quadfdd log` options: training on a labelled log's flight before its onset, and a JSON
entry for every log given, scored or not."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

import flight_sim as fs
from quadfdd.cli import main
from result_schema import valid

pytest.importorskip("pyulog")

FAULT_AT = 30.0


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("log_command")
    return {"faulty": fs.write_hover_ulog(d / "faulty.ulg", 21, fault_at=FAULT_AT),
            "healthy": fs.write_hover_ulog(d / "healthy.ulg", 22)}


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.mark.parametrize("margin", [None, 5.0])
def test_train_on_a_labelled_log_uses_its_flight_before_the_onset_and_says_so(tmp_path, logs, margin):
    from quadfdd.flight.model import FlightFDD

    model = tmp_path / "m.zip"
    extra = [] if margin is None else ["--onset-margin", margin]
    out = run("log", logs["healthy"], "--train", logs["faulty"], *extra, "--save", model, "--json")
    assert out.exit_code == 0, out.output
    cut = FAULT_AT - (1.0 if margin is None else margin)
    note = f"training log faulty.ulg: labelled fault onset at {FAULT_AT:.3f} s; trained on its flight before {cut:.3f} s"
    score = json.loads(out.stdout)["logs"][0]
    assert any(n.startswith(note) for n in score["notes"]), score["notes"]
    fitted = FlightFDD.load(model)
    assert any(n.startswith(note) for n in fitted.notes_)
    # independent of the note: the training segment stops before the cut, the fault's rows never seen
    assert fitted.trained_on_[0]["segment"]["stop_s"] < cut
    text = run("log", logs["healthy"], "--train", logs["faulty"], *extra)
    assert text.exit_code == 0 and f"note: {note}" in text.output


def test_train_on_a_healthy_log_adds_no_onset_note(logs):
    out = run("log", logs["faulty"], "--train", logs["healthy"], "--json")
    assert out.exit_code == 0, out.output
    assert not any("labelled fault onset" in n for n in json.loads(out.stdout)["logs"][0]["notes"])


def test_log_json_lists_every_log_given_with_the_reason_of_those_not_scored(tmp_path, logs):
    broken = tmp_path / "broken.ulg"
    broken.write_bytes(b"ULog\x01\x12\x35\x01" + bytes(range(256)) * 20)
    missing = tmp_path / "missing.ulg"
    out = run("log", logs["faulty"], broken, missing, logs["healthy"], "--json")
    assert out.exit_code == 1
    doc = valid(out.stdout)  # the scored logs under "logs", the others under "errors", as fleet's
    assert [e["source"] for e in doc["logs"]] == ["faulty.ulg", "healthy.ulg"]
    assert [e["source"] for e in doc["errors"]] == ["broken.ulg", "missing.ulg"]
    assert "broken.ulg" in doc["errors"][0]["reason"] and "missing.ulg" in doc["errors"][1]["reason"]
    assert doc["errors"][0]["path"] == str(broken)
    assert out.stderr.strip().splitlines()[-1] == "Error: 2 of 4 log(s) not scored"


def test_several_logs_say_what_they_share_once(logs):
    """The model's notes (training, calibration, stages) are the same for every log it scores: with several
    logs the text says them once, after the logs, and each log keeps the notes that are its own."""
    out = run("log", logs["faulty"], logs["healthy"], "--train", logs["healthy"])
    assert out.exit_code == 0, out.output
    lines = out.output.splitlines()
    budget = [n for n in lines if n.strip().startswith("note: false-alarm budget")]
    assert len(budget) == 1, out.output
    shared_at = lines.index("  (every log above, 2: the notes they share)")
    assert lines.index(budget[0]) > shared_at
    verdicts = [k for k, n in enumerate(lines) if n.startswith(("faulty.ulg: ", "healthy.ulg: "))]
    assert len(verdicts) == 2 and max(verdicts) < shared_at, out.output
    single = run("log", logs["faulty"], "--train", logs["healthy"])
    assert "every log above" not in single.output
    assert sum(n.strip().startswith("note: false-alarm budget") for n in single.output.splitlines()) == 1
