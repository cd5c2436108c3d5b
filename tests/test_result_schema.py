"""The published result schema: a valid JSON Schema shipped in the package, strict enough to refuse a
document of another shape; per-sample series only on request."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import jsonschema
import pytest
from click.testing import CliRunner

from quadfdd.cli import main
from quadfdd.core.jsonutil import SCHEMA, dumps, error_entry, result_schema
from quadfdd.fdd.result import Diagnosis
from result_schema import VALIDATOR, valid

ROOT = Path(__file__).resolve().parents[1]


def test_the_schema_is_a_json_schema_shipped_as_package_data():
    jsonschema.Draft202012Validator.check_schema(result_schema())
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["quadfdd"]
    shipped = {p.relative_to(ROOT / "src" / "quadfdd").as_posix() for pat in data
               for p in (ROOT / "src" / "quadfdd").glob(pat)}
    assert SCHEMA in shipped


def test_the_schema_refuses_documents_of_another_shape():
    good = json.loads(dumps("log", [], key="logs", errors=[error_entry("a/b.ulg", "b.ulg: too short")]))
    assert valid(good)["errors"] == [{"source": "b.ulg", "path": "a/b.ulg", "reason": "b.ulg: too short"}]
    bad = [
        {k: v for k, v in good.items() if k != "errors"},            # no errors list
        {k: v for k, v in good.items() if k != "quadfdd_version"},   # no version
        {**good, "errors": {"a/b.ulg": "too short"}},                # errors as a dict (the old fleet shape)
        {**good, "errors": [{"path": "a/b.ulg", "reason": "x"}]},    # an error without its source
        {**good, "command": "diagnose"},                             # diagnose's results are under runs
        {**good, "runs": []},                                        # two results keys
        {**good, "logs": [{"source": "x.ulg"}]},                     # a log score without its fields
        json.loads(dumps("diagnose", [{"run": 0}], key="runs")),      # a diagnosis without its fields
        json.loads(dumps("evaluate", {"headline": [], "pooled": [], "rows": []})),  # rows beside, not under results
    ]
    for doc in bad:
        assert not VALIDATOR.is_valid(doc), doc


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    folder = tmp_path_factory.mktemp("series")
    runner = CliRunner()
    for args in (["--healthy-runs", "4", "--runs", "0", "--seed", "0", "--out", str(folder / "h.csv")],
                 ["--healthy-runs", "0", "--fault", "B", "--runs", "2", "--seed", "1", "--out", str(folder / "t.csv")]):
        assert runner.invoke(main, ["simulate", "--samples", "400", *args]).exit_code == 0
    assert runner.invoke(main, ["fit", str(folder / "h.csv"), "--out", str(folder / "m.zip")]).exit_code == 0
    return folder


def test_per_sample_series_only_on_request(small):
    runner = CliRunner()
    args = ["diagnose", str(small / "m.zip"), str(small / "t.csv"), "--json"]
    short, full = (runner.invoke(main, args + extra) for extra in ([], ["--series"]))
    assert short.exit_code == full.exit_code == 0, (short.output, full.output)
    short_runs, full_runs = valid(short.stdout)["runs"], valid(full.stdout)["runs"]
    assert all("t" not in r and all(set(s).isdisjoint({"t2", "spe", "slow"}) for s in r["stages"].values())
               for r in short_runs)
    n = len(full_runs[0]["t"])
    assert n > 30 and all(len(s["t2"]) == len(s["spe"]) == n for s in full_runs[0]["stages"].values())
    # the same verdicts either way; the series are the bulk of the document
    strip = [{k: v for k, v in r.items() if k not in ("t", "stages")} for r in full_runs]
    assert strip == [{k: v for k, v in r.items() if k != "stages"} for r in short_runs]
    assert len(short.stdout) * 2 < len(full.stdout)
    # a document without its series still reads back as a Diagnosis (with empty series)
    back = Diagnosis.from_dict(short_runs[0])
    assert back.verdict() == Diagnosis.from_dict(full_runs[0]).verdict() and back.stages["detection"].t2 == []


def test_the_flight_result_schema_describes_every_field_of_the_typed_verdict():
    """Verdict, its episodes, counts and loss of control, and what LogScore adds: each field in the schema,
    described, and nothing else there."""
    from dataclasses import fields

    from quadfdd.flight.log_score import LogScore
    from quadfdd.flight.scoring.verdict import Counts, Episode, LossOfControl, Verdict

    defs = result_schema()["$defs"]
    names = {cls: {f.name for f in fields(cls)} for cls in (Verdict, Counts, Episode, LossOfControl)}
    for cls, key in ((Verdict, "verdict"), (Counts, "counts"), (Episode, "episode"), (LossOfControl, "loss_of_control")):
        props = defs[key]["properties"]
        assert set(props) == names[cls], (key, set(props) ^ names[cls])
        assert set(defs[key]["required"]) == names[cls], key
        assert all("description" in v or "$ref" in v or "oneOf" in v for v in props.values()), key
    own = {f.name for f in fields(LogScore)} - names[Verdict] - {"frame", "evidence_series"}
    assert set(defs["log_score"]["properties"]) == own
    assert all("description" in v for v in defs["log_score"]["properties"].values())
