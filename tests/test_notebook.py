"""Results in a notebook: a short repr (never an array), an HTML card, `to_frame()` of what they hold."""

from __future__ import annotations

import pandas as pd
import pytest

import flight_sim as fs
from quadfdd.plant.experiment import make_dataset
from quadfdd.runs.pipeline import DoubleGranularityFDD


def _shows(result, must: tuple[str, ...]):
    """repr and HTML of `result`; each ``name=value`` of `must` in the repr, its value in the HTML's rows."""
    text = repr(result)
    assert len(text) < 600 and "array(" not in text and "\n" not in text, text
    assert all(m in text for m in must), text
    page = result._repr_html_()
    assert page.startswith(f"<table><caption>{type(result).__name__}</caption>"), page[:200]
    for m in must[1:]:
        name, value = m.split("=")
        assert f"{name}</th><td style='text-align:left'>{value.strip(chr(39))}</td>" in page, (m, page[:800])
    return text, page


@pytest.fixture(scope="module")
def diagnoses():
    train = make_dataset(4, [], 0, samples=400, seed=0, log_rate=500)
    test = make_dataset(0, ["B"], 1, samples=400, seed=1, log_rate=500)
    return DoubleGranularityFDD().fit(train).diagnose(test)


def test_a_diagnosis_is_short_to_print_and_a_frame_of_its_samples(diagnoses):
    d = diagnoses[0]
    text, page = _shows(d, ("Diagnosis(", "run=0", "label='B'"))
    assert f"samples={len(d.t)}" in text and "detection" in page and "t2_limit" in page
    frame = d.to_frame()
    assert list(frame["t"]) == d.t and list(frame["detection_t2"]) == d.stages["detection"].t2
    assert frame["detection_over"].tolist() == d.stages["detection"].over_limit().tolist()
    assert set(d.stages_frame()["stage"]) == set(d.stages)
    assert repr(d.stages["detection"]).startswith("StageResult(variables=")


def test_a_flight_score_and_a_fleet_show_their_verdicts(tmp_path):
    pytest.importorskip("pyulog")
    from quadfdd.flight.fleet import diagnose_fleet
    from quadfdd.flight.model import diagnose_log

    path = fs.write_hover_ulog(tmp_path / "x.ulg", 61, duration=30.0, fault_at=20.0)
    score = diagnose_log(path)
    _shows(score, ("LogScore(", "source='x.ulg'", "onset_s=20.0"))
    frame = score.to_frame()
    assert len(frame) == score.n_scored and {"t", "fast"} <= set(frame)
    assert "start_s" in score._repr_html_()  # the episodes under the card
    fleet = diagnose_fleet([str(path), str(tmp_path / "missing.ulg")])
    _shows(fleet, ("FleetResult(", "scored=1", "executor='serial'"))
    assert fleet.to_frame()["log"].tolist() == ["x.ulg"]


def test_an_evaluation_shows_its_headline():
    from quadfdd.runs.montecarlo import evaluate

    result = evaluate(runs=1, seeds=1, severities=(1.0,), faults=("B",), methods=("residual",), healthy_runs=1,
                      executor="serial")
    _shows(result, ("EvaluationResult(", "methods='residual'", "seeds=1"))
    assert isinstance(result.to_frame(), pd.DataFrame) and "detection_rate" in result._repr_html_()
