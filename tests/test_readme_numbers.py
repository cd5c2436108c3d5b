"""Every measured number of the README is written by a script: between ``<!-- tables:NAME -->`` markers,
which a script in benchmarks/ writes. Outside them a number with a unit of time, speed, memory, ratio or
share or spread (``5 s``, ``µs``, ``%``, ``×``, ``M/s``, ``GB``, ``std``) is a setting, a constant or arithmetic on them, and
is listed in `ALLOWED` with what it is; a measurement typed into the prose fails here."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
NUMBER = re.compile(r"(?<![\w.])\d[\d.,]*(?:\s?[–-]\s?\d[\d.,]*)?\s?(?:ms|µs|s|%|×|x|M samples/s|M/s|GB|MB|min|std)(?!\w)")

#: phrases of the README's prose holding a number with a unit that is no measurement -> what it is
ALLOWED = {
    # confidence levels, limits' quantiles, budgets, thresholds of a rule
    "alarms with their 95 %": "confidence level", "0..K-1 with 95 %": "confidence level",
    "cluster-robust 95 %": "confidence level", "and take its 99 %": "the limit's quantile",
    "below the plain 99 %": "the limit's quantile", "the empirical 99 %": "the limit's quantile",
    "false-alarm budget of 1 %": "the default budget", "replicates' 90 %": "the bootstrap quantile used",
    "when at least 90 %": "the scoreboard's pass mark", "that removes 95 %": "name_share=0.95, a setting",
    "pays at least 20 %": "the rule for keeping a speed trick",
    # the simulated faults and plant
    "blades broken: 30 %": "Fault A's size", "broken: 30 % and 20 %": "Fault A's size",
    "one constant, 4 ×": "four times the base voltage, the rail sum", "at 0.5, 1 and 1.5 ×": "the severities",
    "constant τ_m = 0.05 s": "the motor time constant", "J_r this puts 47 %": "arithmetic on Table 5's constants",
    "zero-order hold, a 2 %": "the disturbance's size", "disturbance (τ 0.05 s": "its correlation time",
    
    "1e-10) on a 2 s": "the length of the integrator check", "rate would be 0.31 s": "155 samples at 500 Hz",
    "transient; **50 Hz** (3.1 s": "155 samples at 50 Hz",
    # settings of the flight pipeline, the link and the studies
    "calibrates on 5 s": "the calibration block", "calibrated on 5 s": "the calibration block",
    "within-flight spread of 5 s": "the calibration block", "6 blocks of 5 s": "the calibration block",
    "window shows (the 5 s": "the calibration block", "(**less than 30 s": "six blocks of 5 s",
    "(the trailing 5 s": "the slow rule's window", "its trailing 5 s": "the motor rule's window",
    "samples of their 5 s": "the rules' window", "rule's trailing 5 s": "the motor rule's window",
    "a spread of 5 s": "the trim rule's blocks", "slow rule's 5 s": "the slow rule's window",
    "calibrated limits for 0.1 s": "the persistence", "episode's first 0.05 s": "the explanation window",
    "explanation window (0.05 s": "the explanation window", "past 30° within 0.2 s": "the loss-of-control rule",
    "every sample for 0.3 s": "the loss-of-control hold", "held past the 0.3 s": "the loss-of-control hold",
    "30° for the 0.3 s": "the loss-of-control hold",
    "alarms more than 0.5 s": "the label-timing margin", "Alarms less than 0.5 s": "the label-timing margin",
    "(or less than 0.5 s": "the label-timing margin", "onset (up to 1 s": "the onset margin",
    "(`--onset-margin`, default 1 s": "the onset margin", "training median for 1 s": "the envelope's rule",
    "below 30°, for 1 s": "ArduPilot's crash check", "the highest 0.5 s": "ArduPilot's motor filter",
    "several-fold between 3 s": "block lengths of the table", "between 3 s and 10 s": "block lengths of the table",
    "(one flight, 10 s": "a block length of the table", "on its first 4 s": "--train-seconds 4",
    "the default 10 s": "--train-seconds' default", "ATTITUDE_TARGET for 1 s": "the setpoint hold",
    "`--setpoint-wait` (10 s": "--setpoint-wait's default", "intervals) is outside 0.5–2×": "the rate check",
    "ATTITUDE more than 1 s": "the reboot rule", "the flight, 4x": "--speed 4",
    "left exceeds 120 s": "fleet's threshold for a cluster", "settled window (1 s": "the settled method's window",
    "output error over 0.5 s": "the identification's window", "full model's 2 s": "the free run's length",
    "the rig over 2 s": "the free run's length",
    "measure on a 3 ×": "the sweep's grid", "`quadfdd model` (10 ×": "the sweep's grid",
    "memory limit (4 GB": "the default memory limit", "full n × n SVD, 0.8 GB": "10 000² doubles",
}


def prose(text: str) -> str:
    """The README without the script-written sections, whitespace folded (phrases may span lines)."""
    return " ".join(re.sub(r"<!-- tables:(\S+) -->.*?<!-- /tables:\1 -->", " ", text, flags=re.S).split())


def typed_numbers(text: str) -> list[str]:
    """The numbers with a unit of `text`'s prose that no `ALLOWED` phrase holds, with their context."""
    flat = prose(text)
    covered = [(m.start(), m.end()) for phrase in ALLOWED for m in re.finditer(re.escape(phrase), flat)]
    return [flat[max(0, m.start() - 40):m.end() + 20] for m in NUMBER.finditer(flat)
            if not any(a <= m.start() and m.end() <= b for a, b in covered)]


def test_no_measurement_is_typed_outside_the_script_written_tables():
    typed = typed_numbers(README.read_text(encoding="utf-8"))
    assert not typed, ("numbers typed into the README's prose: write them with a script in benchmarks/ between "
                       "<!-- tables:NAME --> markers, or remove them (a setting or constant: ALLOWED)", typed)


def test_every_allowed_phrase_is_still_in_the_readme():
    flat = prose(README.read_text(encoding="utf-8"))
    assert not [p for p in ALLOWED if p not in flat], "stale ALLOWED entries: remove them"


def test_the_checker_finds_a_typed_measurement():
    text = README.read_text(encoding="utf-8") + "\n`quadfdd reproduce` takes 9.2 s on a quiet machine, 3× faster.\n"
    assert [t for t in typed_numbers(text) if "9.2 s" in t] and [t for t in typed_numbers(text) if "3×" in t]
    # inside a script's markers the same numbers are the script's
    marked = README.read_text(encoding="utf-8") + "\n<!-- tables:x -->\n9.2 s, 3×\n<!-- /tables:x -->\n"
    assert not typed_numbers(marked)


def test_every_table_has_a_script_that_writes_it():
    names = set(re.findall(r"<!-- tables:(\S+) -->", README.read_text(encoding="utf-8")))
    scripts = {p.name: p.read_text(encoding="utf-8") for p in (ROOT / "benchmarks").glob("*.py")}
    orphans = [n for n in sorted(names) if not any(f'"{n}"' in s or f"'{n}'" in s or f"tables:{n}" in s
                                                   for s in scripts.values())]
    assert not orphans, f"README tables no script in benchmarks/ writes: {orphans}"

