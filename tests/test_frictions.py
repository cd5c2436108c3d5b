"""The command line's small frictions, each fixed and held here: a log exported as a dataset fits, the
base install's default output, no silent overwrite, -q everywhere, exit 2 for a missing input, globs
quoted or not, brace patterns, the wording."""

from __future__ import annotations

import json
import subprocess
import sys

import click
import pytest

import flight_sim as fs
from cli_invoke import one_line, run
from result_schema import valid
from shared_data import DATA


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    pytest.importorskip("pyulog")
    d = tmp_path_factory.mktemp("friction_logs")
    return {"healthy": fs.write_hover_ulog(d / "healthy.ulg", 21),
            "other": fs.write_hover_ulog(d / "other.ulg", 22),
            "faulty": fs.write_hover_ulog(d / "faulty.ulg", 23, fault_at=30.0)}


# ------------------------------------------------------------------ logs -> datasets -> models
def _export_fit_diagnose(tmp_path, healthy, test, *fit_args):
    assert run("export", healthy, "--out", tmp_path / "h.csv", "--airborne").exit_code == 0
    assert run("export", test, "--out", tmp_path / "t.csv", "--airborne").exit_code == 0
    fit = run("fit", tmp_path / "h.csv", "--out", tmp_path / "m.zip", *fit_args)
    assert fit.exit_code == 0, fit.output
    diag = run("diagnose", tmp_path / "m.zip", tmp_path / "t.csv", "--json")
    assert diag.exit_code == 0, diag.output
    return fit.stdout, json.loads(diag.stdout)["runs"]


def test_an_exported_log_fits_with_the_effectiveness_stage_and_says_what_is_absent(tmp_path, logs):
    text, runs = _export_fit_diagnose(tmp_path, logs["healthy"], logs["faulty"])
    stages = text.splitlines()[0]
    # no Vc, no measured rotor speed: auto takes the effectiveness residuals for the motor stage
    assert "motor (effectiveness, " in stages and "rotor (" not in stages, text
    assert "note: stage 'rotor' is absent: it needs" in text and "rotor speeds" in text
    assert "airframe taken as quad-x" in text
    assert len(runs) == 1 and runs[0]["status"] in ("fault", "inconclusive")
    eff = run("fit", tmp_path / "h.csv", "--out", tmp_path / "e.zip", "--fine", "effectiveness")
    assert eff.exit_code == 0 and "stage 'rotor' is absent: it is not part of the effectiveness variable set" in eff.stdout


def test_the_rate_advice_fits_the_source_of_the_data(tmp_path):
    """A slow simulated dataset is told to simulate faster; a log (no *_true columns) is not."""
    import pandas as pd

    sim = tmp_path / "sim.csv"
    assert run("simulate", "--healthy-runs", "3", "--runs", "0", "--samples", "100", "--log-rate", "50",
               "--out", sim).exit_code == 0
    out = run("fit", sim, "--fine", "residual", "--out", tmp_path / "m.zip")
    assert out.exit_code == 1 and "simulate with --log-rate 500" in out.output
    frame = pd.read_csv(sim)
    frame[[c for c in frame.columns if not c.endswith("_true")]].to_csv(tmp_path / "log.csv", index=False)
    out = run("fit", tmp_path / "log.csv", "--fine", "residual", "--out", tmp_path / "m.zip")
    assert out.exit_code == 1 and "--log-rate" not in out.output and "--fine auto" in out.output, out.output


@pytest.mark.skipif(not (DATA / "ardupilot_cutprop" / "hover_good_prop_1.BIN").is_file(),
                    reason="../shared/data/ardupilot_cutprop is absent")
def test_a_real_ardupilot_log_exports_and_fits(tmp_path):
    pytest.importorskip("pymavlink")
    folder = DATA / "ardupilot_cutprop"
    text, runs = _export_fit_diagnose(tmp_path, folder / "hover_good_prop_1.BIN", folder / "hover_25mm_cut_1.BIN")
    # the motor stage: the trim ratios and, as the healthy allocation model with the motor lag explains at
    # least MIN_R2 of this log's angular acceleration, the effectiveness losses too (4 + 4 variables)
    assert "data at 10 Hz, every sample kept (10 Hz)" in text and "motor (effectiveness, 8 variables" in text
    assert "note: stage 'rotor' is absent" in text and "--log-rate" not in text
    # one exported log is one run: the run-level budget cannot be calibrated, and the verdict says so
    assert runs[0]["status"] == "inconclusive" and "calibrated" in runs[0]["reason"]


# ------------------------------------------------------------------ simulate's output
def test_simulate_writes_csv_by_default_and_never_overwrites_silently(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = ["simulate", "--healthy-runs", "1", "--runs", "0", "--samples", "20"]
    out = run(*args)
    assert out.exit_code == 0 and (tmp_path / "data.csv").is_file(), out.output
    assert "1 run x 20 samples" in out.stdout  # not "1 runs"
    before = (tmp_path / "data.csv").read_bytes()
    out = run(*args, "--seed", "1")
    assert out.exit_code == 2 and "exists" in out.output and "--force" in out.output
    assert (tmp_path / "data.csv").read_bytes() == before
    assert run(*args, "--seed", "1", "--force").exit_code == 0
    assert (tmp_path / "data.csv").read_bytes() != before


def test_simulate_to_parquet_without_pyarrow_fails_before_simulating(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # as on the base install: importing it fails
    out = run("simulate", "--healthy-runs", "1", "--runs", "0", "--samples", "20", "--out", tmp_path / "d.parquet")
    assert out.exit_code == 1 and "quadfdd[parquet]" in out.output and not (tmp_path / "d.parquet").exists()


# ------------------------------------------------------------------ -q, exit 2, wording
def test_every_long_command_takes_quiet():
    for command in ("reproduce", "simulate", "model", "fit", "diagnose", "evaluate", "log", "fleet", "rig"):
        assert "-q, --quiet" in run(command, "--help").output, command


@pytest.mark.parametrize("command", ["rig", "tep"])
def test_a_missing_data_folder_exits_2(tmp_path, command):
    for folder in (tmp_path / "nowhere", tmp_path):  # absent, and present without the files
        out = run(command, folder)
        assert out.exit_code == 2 and out.output.startswith("Error: ") and out.output.count("\n") == 1, out.output


def test_rig_writes_no_progress_into_a_pipe(tmp_path):
    """Run as a user would (stderr a pipe): no progress lines, only the one error."""
    proc = subprocess.run([sys.executable, "-m", "quadfdd", "rig", str(tmp_path / "nowhere")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.startswith("Error: ") and "..." not in proc.stderr


def test_fit_says_every_sample_not_every_1_th(tmp_path):
    h = tmp_path / "h.csv"
    assert run("simulate", "--healthy-runs", "3", "--runs", "0", "--samples", "160", "--log-rate", "50",
               "--out", h).exit_code == 0
    out = run("fit", h, "--out", tmp_path / "m.zip", "--fine", "paper", "--decimate", "1")
    assert out.exit_code == 0 and "every sample kept (50 Hz)" in out.stdout and "1-th" not in out.stdout
    out = run("fit", h, "--out", tmp_path / "m.zip", "--fine", "paper", "--decimate", "2")
    assert "every 2nd sample kept (25 Hz)" in out.stdout and "fitted on 3 runs" in out.stdout


def test_params_choices_agree_between_simulate_and_reproduce():
    from quadfdd.cli.pipeline import reproduce_command
    from quadfdd.cli.simulate import simulate_command

    def choices(command):
        return [p for p in command.params if p.name == "preset"][0].type.choices

    from quadfdd.vehicle.params import PARAM_PRESETS

    assert list(choices(simulate_command)) == list(choices(reproduce_command))
    assert sorted(choices(simulate_command)) == sorted(PARAM_PRESETS)


# ------------------------------------------------------------------ fleet: globs and braces
def test_fleet_takes_shell_expanded_paths_and_brace_patterns(tmp_path, logs):
    model = tmp_path / "model.zip"
    assert run("log", logs["faulty"], "--train", logs["healthy"], "--save", model).exit_code == 0
    folder = logs["healthy"].parent
    quoted = run("fleet", folder / "*.ulg", "--model", model, "--serial", "--json")
    assert quoted.exit_code == 0, quoted.output
    expanded = run("fleet", logs["faulty"], logs["healthy"], logs["other"], "--model", model, "--serial", "--json")
    braces = run("fleet", folder / "{faulty,healthy,other}.ulg", "--model", model, "--serial", "--json")
    for out in (expanded, braces):
        assert out.exit_code == 0, out.output
        assert json.loads(out.stdout)["logs"] == valid(quoted.stdout)["logs"]
    assert len(json.loads(braces.stdout)["logs"]) == 3
    table = run("fleet", folder / "{faulty,other}.ulg", "--model", model, "--serial")
    assert table.stdout.rstrip().endswith("2 scored, 0 not scored (serial)"), table.stdout
    missing = run("fleet", folder / "{nothing,none}.ulg", "--model", model, "--serial")
    assert missing.exit_code == 2 and "quote" not in missing.output


def test_brace_expansion_follows_the_shell():
    from quadfdd.flight.fleet import expand_braces

    assert expand_braces("a/{b,c}/*.ulg") == ["a/b/*.ulg", "a/c/*.ulg"]
    assert expand_braces("{a,b{c,d}}x{1,2}") == ["ax1", "ax2", "bcx1", "bcx2", "bdx1", "bdx2"]
    assert expand_braces("x{y}z") == ["x{y}z"] and expand_braces("{a") == ["{a"] and expand_braces("{,x}y") == ["y", "xy"]


# ------------------------------------------------------------------ evaluate's bar, the fleet wording
def test_the_evaluation_bar_moves_per_unit_on_a_pool_with_the_serial_numbers():
    """Two seeds on two local processes: one tick per work unit (not one per seed at the end)."""
    from quadfdd.runs.montecarlo import evaluate

    ticks = []
    options = dict(runs=1, seeds=[0, 1], severities=(1.0,), faults=["motor:1"], methods=("residual",),
                   healthy_runs=2)
    pooled = evaluate(executor="processes", workers=2, progress=ticks.append, **options)
    assert ticks == [1] * 4  # 2 seeds x (healthy + motor:1)
    serial = evaluate(executor="serial", **options)
    assert pooled.rows == serial.rows


def test_an_uncalibrated_verdict_names_candidates_not_faulty_motors():
    from quadfdd.flight.log_score import summary_row

    score = {"source": "a.ulg", "scored_from_s": 0.0, "scored_to_s": 9.0, "onset_s": None, "first_alarm_s": 3.0,
             "delay_s": None, "pre_onset_alarm_share": None, "alarm_rate": 0.1, "detected": True,
             "component_type": "motor", "components": [4]}
    assert summary_row({**score, "status": "inconclusive"})["motors"] == "candidate 4"
    assert summary_row({**score, "status": "fault"})["motors"] == "4"
    assert summary_row({**score, "status": "inconclusive", "components": []})["motors"] == "-"


@pytest.mark.parametrize("args", [
    ["fit", "{missing}.csv", "--out", "{tmp}/m.zip"], ["diagnose", "{missing}.zip", "{missing}.csv"],
    ["log", "{missing}.ulg"], ["export", "{missing}.ulg", "--out", "{tmp}/d.csv"], ["logs-info", "{missing}.ulg"],
    ["fleet", "{missing}.ulg"], ["live", "udpin:127.0.0.1:9", "--model", "{missing}.zip"],
    ["rig", "{missing}"], ["tep", "{missing}"]])
def test_every_missing_input_exits_2_with_one_line(tmp_path, args):
    out = run(*[a.format(missing=tmp_path / "absent", tmp=tmp_path) for a in args])
    assert out.exit_code == 2 and out.output.startswith("Error: ") and out.output.count("\n") == 1, out.output
    assert "absent" in out.output


def test_terminal_tables_round_intervals_and_counts():
    from quadfdd.cli.table import cell

    assert cell([0.0, 0.6023646356164858]) == "[0.00, 0.60]" and cell({"pitch,roll": 2}) == "pitch,roll 2"
    assert cell(None) == "" and cell(0.456) == "0.46" and cell("x") == "x"


# ------------------------------------------------------------------ seeds
def test_every_seed_option_refuses_a_negative_seed_before_any_work():
    """numpy takes no negative seed: `model` and `rig` used to fail after their work as 'a bug in quadfdd'."""
    from quadfdd.cli import main

    seeded = {name: cmd for name, cmd in main.commands.items() if any(p.name == "seed" for p in cmd.params)}
    assert {"model", "rig", "simulate", "reproduce"} <= set(seeded)
    for name, cmd in seeded.items():
        arguments = [p for p in cmd.params if isinstance(p, click.Argument) and p.required]
        out = run(name, "--seed", "-1", *["no-such-input"] * len(arguments))
        assert out.exit_code == 2 and "--seed" in out.output and "-1" in out.output, (name, out.output)


def test_reproduce_says_what_its_first_table_counts(monkeypatch, tmp_path):
    """The first screen a researcher meets: 'detected' on healthy runs and a delay without its unit need a key."""
    import quadfdd.app.reproduce as app

    groups = {"healthy": {"n_runs": 15, "detection_rate": 0.0, "sample_alarm_rate": 0.02},
              "A": {"n_runs": 12, "detection_rate": 1.0, "sample_alarm_rate": 0.9, "expected": {},
                    "mean_delay_samples": 7.75, "top_channel": {"roll": 12}, "physics_channel": {"yaw": 12},
                    "true_channel": {"yaw": 12}, "channel_accuracy": 0.0, "channel_chance": 1 / 3,
                    "type_accuracy": 1.0, "components_accuracy": 1.0}}
    monkeypatch.setattr(app, "reproduce", lambda *a, **k: {"results": {"paper": groups},
                                                           "settings": {"log_rate_hz": 50.0}})
    out = run("reproduce", "--out", tmp_path / "R", "-q")
    assert out.exit_code == 0, out.output
    lines = out.stdout.splitlines()
    assert lines[0].split()[:4] == ["fine", "level", "group", "runs"] and lines[2].split()[:2] == ["paper", "A"]
    key_lines = lines[3:lines.index("")]
    key = " ".join(key_lines)
    assert key.startswith("(detected: ") and "on healthy runs the false alarms" in key and "samples at 50 Hz" in key
    assert "physical truth" in key and "chance" in key and max(map(len, key_lines)) <= 100


def test_reproduce_ends_with_its_evaluations_summary(monkeypatch, tmp_path):
    """The README says reproduce 'ends with a small Monte-Carlo evaluation': its summary is printed (it was
    only in the report), the default method beside the two baselines; none without the evaluation."""
    import quadfdd.app.reproduce as app

    heads = [{"method": m, "detection_rate": d, "false_alarm_rate": f}
             for m, d, f in [("paper", 1.0, 0.0), ("residual", 1.0, 0.0), ("single-pca", 0.45, 0.0),
                             ("prior-residual", 0.27, 1 / 6)]]
    evaluation = {"settings": {"seeds": [0], "runs": 2, "healthy_runs": 6, "faults": ["A", "B", "motor:1"]},
                  "results": {"headline": heads}}
    summary = {"results": {}, "settings": {"log_rate_hz": 50.0}}
    monkeypatch.setattr(app, "reproduce", lambda *a, **k: {**summary, "evaluation": evaluation})
    out = run("reproduce", "--out", tmp_path / "R", "-q")
    assert out.exit_code == 0, out.output
    lines = out.stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("Monte-Carlo evaluation"))
    mine = lines[start:next(i for i, line in enumerate(lines) if line.startswith("report: "))]
    said = " ".join(mine)
    assert said == ("Monte-Carlo evaluation (2 runs of each of 3 fault classes, 6 healthy, seed 0): residual detects "
                    "100 %, false alarms 0 %; single-pca detects 45 %, false alarms 0 %; prior-residual detects 27 %, "
                    "false alarms 17 % (4 methods in the report)"), said
    assert max(map(len, mine)) <= 100
    monkeypatch.setattr(app, "reproduce", lambda *a, **k: {**summary, "evaluation": None})
    assert "Monte-Carlo" not in run("reproduce", "--out", tmp_path / "S", "-q", "--no-evaluation").stdout


def test_an_error_after_ctrl_c_is_the_interrupt_not_a_bug(tmp_path, monkeypatch):
    """Ctrl-C while numba compiles (the first `live` after an install) leaves a half-built function that
    the command's clean-up then calls: its RuntimeError is the interrupt's consequence, said as the
    interrupt (one line, 130), not as 'a bug in quadfdd'; without an interrupt it stays a bug (1)."""
    import quadfdd.cli as cli
    import quadfdd.logs.formats as formats

    def half_compiled(*args, **kwargs):
        raise RuntimeError("no compiled object yet for <Library 'effectiveness_rows'>")

    monkeypatch.setattr(formats, "read_raw", half_compiled)
    out = run("logs-info", tmp_path / "x.ulg")
    assert out.exit_code == 1 and "a bug in quadfdd" in out.output, out.output
    monkeypatch.setitem(cli._SIGINT, "count", 1)
    monkeypatch.setitem(cli._SIGINT, "handled", False)
    one_line(run("logs-info", tmp_path / "x.ulg"), 130, "Error: interrupted")
