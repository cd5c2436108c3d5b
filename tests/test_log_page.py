"""The log page: each log's evidence at the top beside its card, the limits the verdict used drawn on
the charts, one number per claim (a chart's title and the evidence beside it agree), 800 px wide."""

from __future__ import annotations

import html
import re

import numpy as np
import pytest

import flight_sim as fs
from quadfdd.report.check import check_page, render_problems

pytest.importorskip("pyulog")


@pytest.fixture(scope="module")
def scored(tmp_path_factory):
    from quadfdd.flight.model import FlightFDD, diagnose_log
    from quadfdd.logs.read import read_log

    d = tmp_path_factory.mktemp("page")
    good = [read_log(fs.write_hover_ulog(d / f"g{k}.ulg", 70 + k)) for k in range(2)]
    model = FlightFDD().fit(good)
    path = fs.write_hover_ulog(d / "faulty.ulg", 72, fault_at=30.0)
    return d, diagnose_log(path, model)


def test_the_evidence_stands_at_the_top_beside_the_card(scored):
    from quadfdd.report.flight_charts import write_log_report

    d, score = scored
    page = write_log_report(d / "rep", [score])
    text = page.read_text()
    section = text[text.index("Log 1: faulty.ulg</h2>"):]
    first_figure, evidence = section.index("<figure"), section.index("<b>evidence</b>")
    assert section.index("<div class='cards'>") < evidence < first_figure  # card, evidence, then the charts
    assert all(html.escape(e) in section[:first_figure] for e in score.evidence)
    assert check_page(page) == []
    assert render_problems(page) in (None, [])  # fits an 800 px window (None: no browser here)


def test_the_chart_draws_the_limits_the_verdict_used(scored):
    _, score = scored
    ev = score.evidence_series
    t, fast = np.asarray(ev["t"]), np.asarray(ev["fast"])
    for e in score.episodes:  # every episode starts where its rule's statistic is over the limit drawn (1)
        i = int(np.searchsorted(t, e.start_s))
        if e.rule == "fast":
            assert fast[i] > 1.0, e
        elif e.rule == "motor":  # the motor stage's mean, or the named motor's own loss mean, over its limit
            means = [ev["motor_mean"]] if "motor_mean" in ev else [ev["motor_means"][c] for c in score.components]
            assert any(m[i] >= 1.0 for m in means), e
    assert "motor_mean" in ev or "motor_means" in ev


def test_a_chart_title_and_the_evidence_beside_it_give_one_number(scored):
    from quadfdd.report.charts import fine_state

    _, score = scored
    said = [re.search(r"fine: the (\w+)-level statistics raise a persistent alarm \(mean ([\d.]+) x limit", e)
            for e in score.evidence]
    said = [m for m in said if m]
    assert said, score.evidence  # the faulty log's explanation names a fine stage
    for m in said:
        stage = score.diagnosis.stages[m.group(1)]
        assert f"mean {m.group(2)} x limit" in fine_state(stage), (fine_state(stage), m.group(0))


def test_the_chart_series_are_computed_when_first_read_and_pickle_as_a_dict(scored):
    """Scoring a log leaves its chart series uncomputed until a chart (or anyone) reads them; they are then
    the scorer's series, and a pickled result carries them as a plain dict."""
    import pickle

    from quadfdd.flight.log_score import LazySeries

    _, score = scored
    copy = pickle.loads(pickle.dumps(score))
    lazy = score.evidence_series
    assert isinstance(lazy, LazySeries) and type(copy.evidence_series) is dict
    assert sorted(lazy) == sorted(copy.evidence_series) and {"t", "fast", "motor"} <= set(lazy)
    np.testing.assert_array_equal(lazy["fast"], copy.evidence_series["fast"])
    assert len(lazy["t"]) == score.n_scored


def test_the_summary_card_gives_a_long_reason_in_its_first_clauses_and_the_section_whole():
    from quadfdd.report.flight_charts import CARD_REASON_CHARS, first_clause

    reason = ("the model's calibration is uncertain: 12.4 s of training, fewer than the 30 s its limits need; "
              "train on more healthy flights of this vehicle, or longer ones, so that the limits can be trusted")
    short = first_clause(reason)
    assert short == "the model's calibration is uncertain: 12.4 s of training, fewer than the 30 s its limits need …"
    assert len(short) <= CARD_REASON_CHARS + 2 and reason.startswith(short[:-2])
    assert first_clause("no fault found") == "no fault found"
    assert first_clause("x" * 300).endswith(" …") and len(first_clause("x" * 300)) == CARD_REASON_CHARS + 2
