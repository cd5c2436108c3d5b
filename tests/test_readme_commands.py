"""Every command the README and docs/*.md show is run here, on small inputs, so that none can crash unnoticed.

`documented()` extracts the shell lines of every fenced ``bash``/``sh`` block and every inline
`` `quadfdd ...` `` / `` `pip install ...` `` span of README.md and docs/*.md. Each must be listed below:
run (verbatim, or with smaller ``--runs``/``--seeds``/``--samples`` and a temporary folder: `RUN`), an
install line (checked to keep the editable install: `INSTALL`), run by another named test
(`ELSEWHERE`), or an option named in prose whose full command is run here (`FRAGMENTS`). A synopsis
(``[--opt a|b]``, ``FILE...``) is checked against the command's own options and choices. A command
the docs gain without being listed here fails `test_every_documented_command_is_listed`.

Commands that need ../shared/data skip when it is absent; ``live`` on UDP runs as a process against the
documented ``quadfdd replay`` (a process too) on a free port of 127.0.0.1 instead of 14550.
"""

from __future__ import annotations

import os
import re
import shlex
from pathlib import Path

import pytest
from click.testing import CliRunner
from scipy import stats

import flight_sim as fs
from quadfdd.cli import main
from quadfdd.report.check import check_page, render_problems
from result_schema import valid
from shared_data import DATA

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: documented command -> (scenario, the arguments actually run after ``quadfdd``)
RUN = {
    "quadfdd reproduce --out report": ("reproduce", "reproduce --out report --seeds 2"),
    "quadfdd reproduce --seeds 10": ("reproduce", "reproduce --out report --seeds 2"),
    "quadfdd reproduce --seeds 2": ("reproduce", "reproduce --out report --seeds 2"),
    "quadfdd simulate --healthy-runs 15 --runs 0 --seed 0 --out healthy.csv":
        ("chain", "simulate --healthy-runs 6 --runs 0 --seed 0 --samples 800 --out healthy.csv"),  # verbatim:
    # tests/test_pipeline.py::test_readme_cli_path_names_the_faulty_rotors runs the four commands as shown and checks the components
    "quadfdd simulate --healthy-runs 0 --fault A --fault rotor:3 --runs 3 --seed 1 --out test.csv":
        ("chain", "simulate --healthy-runs 0 --fault A --fault rotor:3 --runs 3 --seed 1 --samples 800 --out test.csv"),
    "quadfdd fit healthy.csv --out model.zip": ("chain", "fit healthy.csv --out model.zip"),
    "quadfdd diagnose model.zip test.csv --json": ("chain", "diagnose model.zip test.csv --json --report diag"),
    'quadfdd evaluate --seeds 40 --faults ""':
        ("evaluate", 'evaluate --seeds 1 --faults "" --runs 1 --healthy-runs 2 --serial'),
    "quadfdd evaluate --seeds 10 --runs 2 --healthy-runs 12 --json":
        ("evaluate", "evaluate --seeds 1 --runs 1 --healthy-runs 2 --faults A,motor:2 --severities 1 --serial "
                     "--json --out evaluation"),
    "quadfdd tep ../shared/data/tep": ("tep", "tep {DATA}/tep"),
    "quadfdd tep ../shared/data/tep --json": ("tep", "tep {DATA}/tep --json"),
    "quadfdd log flight.ulg": ("logs", "log flight.ulg"),
    "quadfdd log x.ulg --train good1.ulg --train good2.ulg --save model.zip":
        ("logs", "log x.ulg --train good1.ulg --train good2.ulg --save model.zip"),
    "quadfdd fleet 'logs/**/*.ulg' --model model.zip": ("logs", "fleet 'logs/**/*.ulg' --model model.zip --workers 1"),
    "quadfdd live udpin:127.0.0.1:14550 --model model.zip --max-samples 5000":
        ("stream", "live udpin:127.0.0.1:14550 --model model.zip --max-samples 5000 --wait 120"),
    "quadfdd live udpin:127.0.0.1:14550 --model model.zip --notify --wait 60":
        ("stream", "live udpin:127.0.0.1:14550 --model model.zip --notify --wait 120"),
    "quadfdd replay x.ulg udpout:127.0.0.1:14550 --speed 4 --listen 6":
        ("stream", "replay x.ulg udpout:127.0.0.1:14550 --speed 4 --listen 6"),
    "quadfdd replay x.ulg x.tlog": ("stream", "replay x.ulg x.tlog"),
    "quadfdd live x.tlog --model model.zip --json": ("stream", "live x.tlog --model model.zip --json"),
    "quadfdd export LOG --out d.csv --airborne": ("export", "export flight.ulg --out d.csv --airborne"),
    "quadfdd fit d.csv": ("export", "fit d.csv"),
    "quadfdd log a.BIN b.BIN --train good.BIN --report rep": ("bin", "log a.BIN b.BIN --train good.BIN --report rep"),
    "quadfdd fleet 'logs/*.BIN' --serial --json": ("bin", "fleet 'logs/*.BIN' --serial --json"),
}
#: install lines: they must keep an editable install (`pip install -e`), so that a second one does not
#: silently replace the first with a copy
INSTALL = ['pip install -e ".[speed]"', 'pip install -e ".[test]"', 'pip install -e ".[logs]"',
           'pip install -e ".[fleet]"', "pip install -e .", 'pip install -e ".[logs,fleet]"']
#: commands run by another test (named: the test must exist and show the command)
ELSEWHERE = {
    "python -m pytest": (".ci/run", "python -m pytest"),
    "python -m pytest -m slow": (".ci/run", "python -m pytest -m slow"),
    "quadfdd rig ../shared/data/quanser_hover --report DIR [--json]":
        ("tests/test_rig.py", '["rig", str(RIG), "--report", str(tmp_path), "--json"]'),
    "quadfdd fit --fine paper": ("tests/test_pipeline.py", '["fit", str(h), "--fine", "paper", "--out"'),
    # a row of the speed table: the benchmark that writes the row runs the command (check=True) to time it
    "quadfdd log --train hover_good_prop_1 --train hover_good_prop_2 hover_25mm_cut_1":
        ("benchmarks/flight_logs.py", '"log", "--train", str(hover[0]), "--train", str(hover[1]),'),
}
#: an option named in prose, with the scenario that runs it in full
FRAGMENTS = {"quadfdd diagnose --report": "chain", "quadfdd evaluate --out": "evaluate",
             "quadfdd log --report": "bin", "quadfdd log --json": "logs", "quadfdd ...": None}


def documented() -> list[tuple[str, str]]:
    """(file, command) of every shell line of a fenced block and every inline quadfdd/pip span."""
    found = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        for block in re.finditer(r"```(?:bash|sh|shell|console)\n(.*?)```", text, re.S):
            for line in block.group(1).splitlines():
                command = re.sub(r"\s+#.*$", "", line).strip()  # a trailing comment, as the shell drops it
                if not command:
                    continue
                for part in command.split("&&"):
                    found.append((doc.name, part.strip()))
        for span in re.finditer(r"`((?:quadfdd |pip install |python -m )[^`]*)`", text):
            command = " ".join(span.group(1).split())
            found.append((doc.name, command))
    return found


def _is_synopsis(command: str) -> bool:
    return bool(re.search(r"\[|\\\||\.\.\.|\b[A-Z][A-Z_]{2,}\b", command)) and command not in ELSEWHERE


def _is_name(command: str) -> bool:
    return re.fullmatch(r"quadfdd [a-z-]+", command) is not None


def test_every_documented_command_is_listed():
    listed = set(RUN) | set(INSTALL) | set(ELSEWHERE) | set(FRAGMENTS)
    missing = sorted({f"{doc}: {c}" for doc, c in documented()
                      if c not in listed and not _is_synopsis(c) and not _is_name(c)})
    assert not missing, "documented commands no test runs (list them in tests/test_readme_commands.py):\n" + \
        "\n".join(missing)
    shown = {c for _, c in documented()}
    stale = sorted(c for c in set(RUN) | set(ELSEWHERE) if c not in shown)
    assert not stale, f"listed commands the docs no longer show: {stale}"
    # every scenario of RUN is one of the tests below
    assert {s for s, _ in RUN.values()} | {s for s in FRAGMENTS.values() if s} == set(SCENARIOS)


def test_install_lines_keep_the_editable_install():
    lines = [c for _, c in documented() if c.startswith("pip install")]
    assert lines and all(c in INSTALL for c in lines), [c for c in lines if c not in INSTALL]
    assert all(c.startswith("pip install -e ") for c in INSTALL)


def test_commands_run_elsewhere_are_run_there():
    for command, (where, shown) in ELSEWHERE.items():
        assert shown in (ROOT / where).read_text(encoding="utf-8"), (command, where)


def test_every_synopsis_names_real_options_and_choices():
    """`[--fine residual|paper]` in a table must be options and choices the command really has."""
    commands = main.commands
    checked = 0
    for doc, text in documented():
        if not text.startswith("quadfdd ") or not _is_synopsis(text) or text in FRAGMENTS:
            continue
        words = text.replace("\\|", "|").split()
        name = words[1]
        assert name in commands, f"{doc}: {text}: no command {name!r}"
        params = {opt: p for p in commands[name].params for opt in getattr(p, "opts", [])}
        for i, word in enumerate(words[2:], start=2):
            for opt in re.findall(r"(--?[a-z][a-z0-9-]*)", word.strip("[]")):
                if not word.strip("[]").startswith(opt) and "|" + opt not in word:
                    continue
                assert opt in params, f"{doc}: {text}: {name} has no option {opt}"
                choices = getattr(params[opt].type, "choices", None)
                nxt = words[i + 1].strip("[]") if i + 1 < len(words) else ""
                if choices and nxt and not nxt.startswith("-") and "|" in nxt:
                    for choice in nxt.split("|"):
                        assert choice in choices, f"{doc}: {text}: {opt} has no choice {choice!r} ({choices})"
                checked += 1
    assert checked > 40


def _runs(scenario: str) -> list[list[str]]:
    """The argument lists of a scenario, in the order the docs show them, without repeats."""
    seen, out = set(), []
    for documented_as, (name, args) in RUN.items():
        if name == scenario and args not in seen:
            seen.add(args)
            out.append(shlex.split(args.replace("{DATA}", str(DATA))))
    return out


def assert_page_reads(path) -> None:
    """The page parses, and in headless Chromium (where installed) fits its column with legible text."""
    assert check_page(path) == []
    assert render_problems(path) in (None, [])  # None: no browser here


def invoke(args):
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, (args, result.output)
    return result


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _verdict_lines(out: str) -> list[str]:
    """The logs named by `quadfdd log`'s output: one 'LOG: verdict' line each, its evidence indented below."""
    return [line.split(":")[0] for line in out.splitlines() if line and not line.startswith(" ")]


def scenario_reproduce(workdir):
    (args,) = _runs("reproduce")
    out = invoke(args).stdout
    assert "report: report/index.html" in out and "over seeds 0..1" in out
    assert "Monte-Carlo evaluation (2 runs of each of" in out  # the README: it ends with a small evaluation
    lines = out.splitlines()
    assert max(map(len, lines)) <= 100  # the terminal's tables fit 100 columns (every column with --wide)
    rows = lines[lines.index(next(line for line in lines if line.startswith("over seeds"))) + 2:-1]
    summary = valid(workdir / "report" / "summary.json")
    assert {"settings", "results"} <= set(summary)
    # the table printed over seeds is the summary's and the page's
    assert [(r["variant"], r["group"], r["seeds"]) for r in summary["over_seeds"]] == [
        (line.split()[0], line.split()[1], 2) for line in rows]
    assert "Over seeds 0..1" in (workdir / "report" / "index.html").read_text()
    # one row per fine-level variant and group (healthy, A, B), over the two seeds
    variants = list(summary["results"])
    assert len(rows) == 3 * len(variants) and [line.split()[0] for line in rows[::3]] == variants
    assert all(line.split()[2] == "2" for line in rows)
    assert_page_reads(workdir / "report" / "index.html")


def scenario_chain(workdir):
    for args in _runs("chain"):
        result = invoke(args)
    runs = valid(result.stdout)["runs"]
    assert len(runs) == 6 and {r["label"] for r in runs} == {"A", "rotor:3"}
    assert "t" not in runs[0] and "t2" not in runs[0]["stages"]["detection"]  # series only with --series
    assert valid(workdir / "diag" / "diagnoses.json")["runs"] == runs
    assert_page_reads(workdir / "diag" / "index.html")


def _table_rows(lines: list[str], headers: list[str]) -> list[dict]:
    """The rows of the first table of a command's output, by those of its column `headers` it shows (a header
    may hold spaces; cells may be blank)."""
    headers = [h for h in headers if h in lines[0]]
    starts = [lines[0].index(h) for h in headers]
    rows = []
    for line in lines[1:]:
        if not line.strip():
            break
        cells = [line[a:b].strip() for a, b in zip(starts, [*starts[1:], None])]
        rows.append(dict(zip(headers, cells)))
    return rows


def scenario_evaluate(workdir):
    table, as_json = (invoke(args).stdout for args in _runs("evaluate"))
    lines = table.splitlines()
    assert max(map(len, lines)) <= 100  # the terminal's tables fit 100 columns (every column with --wide)
    rows = _table_rows(lines, ["method", "detection", "delay", "channel (chance)", "type", "components",
                               "false alarms [95 %]"])
    assert {"paper", "residual", "single-pca", "prior-residual"} <= {r["method"] for r in rows}
    n = 2  # healthy runs: --healthy-runs 2, one seed
    for row in rows:  # k of n healthy runs alarmed, and its exact interval from the beta quantiles (in %)
        rate, lo, hi = (int(v) / 100 for v in re.fullmatch(r"(\d+) % \[(\d+), (\d+)\]",
                                                            row["false alarms [95 %]"]).groups())
        k = round(rate * n)
        assert abs(rate - k / n) <= 0.005, row
        assert abs(lo - (stats.beta.ppf(0.025, k, n - k + 1) if k else 0.0)) <= 0.006, row
        assert abs(hi - (stats.beta.ppf(0.975, k + 1, n - k) if k < n else 1.0)) <= 0.006, row
    doc = valid(as_json)
    assert doc["command"] == "evaluate" and doc["results"]["rows"]
    assert valid(workdir / "evaluation" / "evaluation.json")["results"]["rows"] == doc["results"]["rows"]
    assert_page_reads(workdir / "evaluation" / "index.html")


def scenario_tep(workdir):
    if not (DATA / "tep" / "d00.dat").is_file():
        pytest.skip("../shared/data/tep is absent")
    table, as_json = _runs("tep")
    out = invoke(table).stdout.splitlines()
    idv4 = next(line for line in out if line.split()[0] == "IDV(4)")
    assert idv4.split()[-1] == "XMV(10)" and len([line for line in out if line.strip().startswith("IDV(")]) == 21
    doc = valid(invoke(as_json).stdout)  # what benchmarks/tep_table.py writes the README's table from
    rows = {r["name"]: r for r in doc["results"]["faults"]}
    assert rows["IDV(4)"]["top_spe_contribution"] == "XMV(10)" and len(rows) == 22
    shown = next(line for line in out if line.split()[0] == "IDV(4)").split()
    assert f"{100 * rows['IDV(4)']['spe_detection']:.1f}" == shown[2]  # the JSON is the table's numbers
    # and the README's table is what its script writes from this document now (not a stale copy)
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import tep_table
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert re.search(r"<!-- tables:tep -->\n(.*?)\n<!-- /tables:tep -->", readme, re.S).group(1) == tep_table.table(doc)


def scenario_logs(workdir):
    pytest.importorskip("pyulog")
    fs.write_hover_ulog(workdir / "flight.ulg", 31)
    fs.write_hover_ulog(workdir / "x.ulg", 32, fault_at=30.0)
    fs.write_hover_ulog(workdir / "good1.ulg", 33)
    fs.write_hover_ulog(workdir / "good2.ulg", 34)
    (workdir / "logs" / "a").mkdir(parents=True)
    os.link(workdir / "x.ulg", workdir / "logs" / "a" / "x.ulg")
    os.link(workdir / "flight.ulg", workdir / "logs" / "flight.ulg")
    outputs = {}
    for args in _runs("logs"):
        outputs[args[0], len(outputs)] = invoke(args).stdout
    assert _verdict_lines(outputs["log", 0]) == ["flight.ulg"]
    assert (workdir / "model.zip").is_file()
    fleet = outputs["fleet", 2].splitlines()
    # sorted by path: logs/a/x.ulg first; both scored
    assert [line.split()[0] for line in fleet[1:3]] == ["x.ulg", "flight.ulg"]
    assert fleet[-1].startswith("2 scored, 0 not scored"), fleet[-1]
    as_json = invoke(["log", "flight.ulg", "--json"]).stdout
    assert valid(as_json)["logs"][0]["source"] == "flight.ulg"


def scenario_bin(workdir):
    folder = DATA / "ardupilot_cutprop"
    if not (folder / "hover_good_prop_1.BIN").is_file():
        pytest.skip("../shared/data/ardupilot_cutprop is absent")
    pytest.importorskip("pymavlink")
    for name, source in (("a.BIN", "hover_25mm_cut_1.BIN"), ("b.BIN", "hover_good_prop_2.BIN"),
                         ("good.BIN", "hover_good_prop_1.BIN")):
        (workdir / name).symlink_to(folder / source)
    (workdir / "logs").mkdir()
    for source in ("hover_25mm_cut_1.BIN", "hover_good_prop_2.BIN"):
        (workdir / "logs" / source).symlink_to(folder / source)
    log, fleet = (invoke(args).stdout for args in _runs("bin"))
    assert _verdict_lines(log) == ["a.BIN", "b.BIN"]
    assert_page_reads(workdir / "rep" / "index.html")
    assert [s["source"] for s in valid(workdir / "rep" / "scores.json")["logs"]] == ["a.BIN", "b.BIN"]
    doc = valid(fleet)
    assert doc["command"] == "fleet" and [s["source"] for s in doc["logs"]] == ["hover_25mm_cut_1.BIN",
                                                                                "hover_good_prop_2.BIN"]


def scenario_export(workdir):
    pytest.importorskip("pyulog")
    fs.write_hover_ulog(workdir / "flight.ulg", 35)
    export, fit = (invoke(args).stdout for args in _runs("export"))
    assert export.startswith("wrote d.csv: flight.ulg as run 0, ") and "not written" in export
    assert "motor (effectiveness, " in fit and "note: stage 'rotor' is absent" in fit
    assert (workdir / "model.zip").is_file()


def scenario_stream(workdir):
    """replay -> live through a .tlog (in this process), and through UDP on 127.0.0.1 (two processes, live
    bound first): what arrives in time is the machine's business, so the checks hold for any share."""
    pytest.importorskip("pyulog")
    pytest.importorskip("pymavlink")
    from live_replay import free_udp_port, quadfdd_process

    fs.write_hover_ulog(workdir / "x.ulg", 36, duration=30.0, fault_at=20.0)
    for name, seed in (("good1.ulg", 37), ("good2.ulg", 38)):
        fs.write_hover_ulog(workdir / name, seed)
    invoke(["log", "x.ulg", "--train", "good1.ulg", "--train", "good2.ulg", "--save", "model.zip"])
    runs = _runs("stream")
    lives = [a for a in runs if a[0] == "live" and a[1].startswith("udpin:")]
    (replay,) = [a for a in runs if a[0] == "replay" and a[2].startswith("udpout:")]
    for args in (a for a in runs if a not in lives and a != replay):
        out = invoke(args).stdout
    events = [valid(line) for line in out.splitlines()]
    assert events[-1]["kind"] == "summary" and events[-1]["samples"] == 1501 and events[-1]["stream"]["lost"] == 0
    assert any(e["kind"] == "verdict" for e in events)
    for live in lives:
        port = str(free_udp_port())
        listener, sender = quadfdd_process(*[a.replace("14550", port) for a in live], cwd=workdir), None
        try:
            assert listener.stderr.readline().startswith("listening on")  # the port is bound
            sender = quadfdd_process(*[a.replace("14550", port) for a in replay], cwd=workdir)
            sent, sent_err = sender.communicate(timeout=600)
            text, err = listener.communicate(timeout=600)
        finally:
            for proc in (listener, sender):
                if proc is not None and proc.poll() is None:
                    proc.kill()
        # per sample SYS_STATUS, SERVO_OUTPUT_RAW, ATTITUDE_TARGET, ATTITUDE; a HEARTBEAT a second (31 in 30 s)
        assert sender.returncode == 0 and f"sent {4 * 1501 + 31} messages (1501 samples" in sent_err, sent_err
        assert listener.returncode == 0, err
        lines = text.splitlines()
        assert lines[-1].split(",")[0].endswith("samples") and int(lines[-1].split()[0]) <= 1501
        stream = next(line for line in lines if line.startswith("stream: system 1, "))
        assert "0 duplicated, 0 out of order, 0 undecodable" in stream
        told = [line for line in sent.splitlines() if line.startswith("STATUSTEXT ")]
        if "--notify" in live:
            notified = next(line for line in lines if line.startswith("ground station told: "))
            assert len(told) <= int(notified.split()[3])
            assert all(line.endswith("(from system 1, component 191)") and " FDD: " in line for line in told)
        else:
            assert told == []


SCENARIOS = {"export": scenario_export, "reproduce": scenario_reproduce, "chain": scenario_chain, "evaluate": scenario_evaluate,
             "tep": scenario_tep, "logs": scenario_logs, "bin": scenario_bin, "stream": scenario_stream}


#: the long end-to-end scenarios, kept out of the default run (CI runs them: python -m pytest -m slow)
SLOW = {"reproduce", "stream"}


@pytest.mark.parametrize("scenario", [pytest.param(s, marks=pytest.mark.slow) if s in SLOW else s
                                      for s in sorted(SCENARIOS)])
def test_documented_commands_run(scenario, workdir):
    SCENARIOS[scenario](workdir)


def test_the_readmes_python_example_runs_and_says_what_the_command_line_says(tmp_path, monkeypatch):
    """The README's Python example, on fewer runs, prints one verdict per run, and they are the verdicts
    `quadfdd fit` + `quadfdd diagnose` give on the same data (the library's defaults are the command's)."""
    import contextlib
    import io

    import quadfdd.plant.experiment as experiment

    (block,) = [b for b in re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"),
                                      flags=re.S) if "DoubleGranularityFDD().fit(" in b]
    made = []

    def smaller(healthy_runs, faults, runs, **kw):  # fewer runs of the same length and rate, kept for the CLI
        made.append(experiment.make_dataset(min(healthy_runs, 6), faults, min(runs, 1), **kw))
        return made[-1]

    imports = [line for line in block.splitlines() if line.startswith("from ")]
    scope = {}
    exec("\n".join(imports), scope)
    scope["make_dataset"] = smaller
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec("\n".join(line for line in block.splitlines() if line not in imports), scope)
    lines = printed.getvalue().splitlines()
    assert len(lines) == made[1]["run"].nunique() and scope["rbc"].window.settle == 1.0
    monkeypatch.chdir(tmp_path)
    made[0].to_csv("train.csv", index=False)
    made[1].to_csv("test.csv", index=False)
    runner = CliRunner()
    assert runner.invoke(main, ["fit", "train.csv", "-q"]).exit_code == 0
    out = runner.invoke(main, ["diagnose", "model.zip", "test.csv", "-q"])
    assert out.exit_code == 0, out.output
    cli = [line.split(": ", 1)[1] for line in out.stdout.splitlines()]
    assert [line.split(" ", 2)[2] for line in lines] == cli
    assert any("fault" in v and "no fault" not in v for v in cli)  # the example finds its faults
