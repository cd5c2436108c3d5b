"""The figure-by-figure scoreboard: its per-run reading against hand-made runs, and its script end to end."""

import runpy
import sys
from pathlib import Path

from quadfdd.app.figures import FIGURES, figure_rows, measure_run
from quadfdd.fdd.result import Diagnosis, StageResult

ROOT = Path(__file__).resolve().parents[1]


def _stage(t2, spe, t2_limit=1.0, spe_limit=1.0):
    return StageResult(variables=["a", "b"], t2=list(t2), spe=list(spe), t2_limit=t2_limit, spe_limit=spe_limit,
                       alarmed=False, first_alarm=None, strength=0.0)


def test_a_statistic_exceeds_only_with_a_persistent_stretch():
    # motor T² over its limit at two isolated samples, then three in a row from sample 40 on: Fig. 20 holds
    # (persistence 3) and the 3-sample peak is the smallest of the best three in a row
    t2 = [0.5] * 50
    t2[10] = t2[20] = 5.0
    t2[40:43] = [2.0, 3.0, 2.5]
    spe = [0.1] * 50
    det = _stage([3.0] * 50, [3.0] * 50)
    diag = Diagnosis(run=0, label="B", detected=True, first_alarm=0, delay=0,
                     stages={"detection": det, "motor": _stage(t2, spe), "rotor": _stage([0.2] * 50, [0.2] * 50)},
                     component_type="motor", components=[1, 4])
    rec = measure_run(diag, persistence=3, dt=0.02)
    assert rec[20]["ok"] and rec[20]["ratio"] == 2.0
    assert not rec[19]["ok"]  # motor SPE never over
    assert rec[21]["ok"] and rec[22]["ok"] and rec[23]["ok"]
    assert rec[14]["ok"] and rec[15]["ok"]  # over from sample 0
    diag.stages["motor"].t2[41] = 0.5
    assert not measure_run(diag, persistence=3)[20]["ok"]  # no three in a row any more


def test_rows_cover_every_figure_and_mark_agreement():
    ok = {fig: {"ok": True, "persistence": 3} for fig in FIGURES}
    rows = figure_rows([ok] * 9 + [{**ok, 13: {"ok": False, "named": [1], "type": "rotor", "persistence": 3}}],
                       {"jxx": 0.0552, "jyy": 0.0552, "tau_b": ["tau_b_roll"], "tau_b_why": ""})
    assert [r["figure"] for r in rows] == [f"Fig. {k}" for k in range(4, 24)]
    by = {r["figure"]: r for r in rows}
    assert by["Fig. 13"]["reproduced"] == "✓" and by["Fig. 13"]["runs agreeing [95 %]"].startswith("0.90")
    bad = figure_rows([{18: {"ok": False, "top": "pitch", "persistence": 3}}],
                      {"jxx": 0.0552, "jyy": 0.0552, "tau_b": ["tau_b_roll"], "tau_b_why": ""})
    assert bad[0]["reproduced"] == "✗" and "0.0000 kg·m²" in bad[0]["why not"]


def test_the_script_writes_a_row_per_figure_into_the_readme(tmp_path, monkeypatch):
    readme = tmp_path / "README.md"
    readme.write_text("before\n<!-- tables:figures -->\nold\n<!-- /tables:figures -->\nafter\n")
    monkeypatch.setattr(sys, "argv", ["paper_figures.py", "--seeds", "1", "--workers", "1", "--readme", str(readme)])
    runpy.run_path(str(ROOT / "benchmarks" / "paper_figures.py"), run_name="__main__")
    text = readme.read_text()
    for k in range(4, 24):
        assert f"| Fig. {k} |" in text
    assert "old" not in text and text.startswith("before") and text.endswith("after\n")
    assert "Fig. 13 | A | rotor contributions name the front and back rotors (1, 3) | 1.00" in text
