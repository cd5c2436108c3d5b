"""The report pages as a reader meets them: the HTML parses, every image exists and has a caption, the
contents link to real sections, verdict cards lead the page, every chart has titles and axis labels."""

from __future__ import annotations

import shutil
import subprocess

import pytest

import flight_sim as fs
from quadfdd.fdd.run_window import RunWindow
from quadfdd.plant.experiment import make_dataset
from quadfdd.report import charts
from quadfdd.report.check import check_page
from quadfdd.runs.pipeline import DoubleGranularityFDD

N = 1201  # 2.4 s at 500 Hz -> 121 samples at 50 Hz


@pytest.fixture(scope="module")
def diagnosed():
    train = make_dataset(6, [], 0, samples=N, seed=31, log_rate=500)
    fdd = DoubleGranularityFDD(window=RunWindow(decimate=10)).fit(train)
    test = make_dataset(1, ["A", "B"], 1, samples=N, seed=32, log_rate=500)
    return fdd, fdd.diagnose(test)


def assert_readable(fig):
    """Every panel of a chart has a title (or the figure one) and a y label, every column of panels an x label."""
    suptitle = fig._suptitle.get_text() if fig._suptitle is not None else ""
    panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>" and ax.has_data()]
    assert panels
    columns: dict = {}
    for ax in panels:
        assert ax.get_title() or suptitle, "a panel without a title"
        # a panel needs its own y label unless it has no y tick labels (it shares its neighbour's rows)
        assert ax.get_ylabel() or not any(t.get_text() for t in ax.get_yticklabels()), \
            f"no y label on {ax.get_title()!r}"
        columns.setdefault(round(ax.get_position().x0, 3), []).append(ax.get_xlabel())
    assert all(any(labels) for labels in columns.values()), "a column of panels without an x label"
    charts.plt.close(fig)


def test_check_page_finds_what_a_reader_would_trip_on(tmp_path):
    (tmp_path / "a.png").write_bytes(b"png")
    (tmp_path / "index.html").write_text(
        "<!doctype html><html><head><title>t</title></head><body><nav class='toc'><a href='#x'>x</a>"
        "<a href='#gone'>gone</a></nav><h2 id='x'>x</h2><figure><img src='a.png' alt='a'><figcaption>a chart"
        "</figcaption></figure><img src='missing.png'><img src='../escape.png' alt='e'><div><p>open</div>"
        "</body></html>")
    problems = "\n".join(check_page(tmp_path / "index.html"))
    assert "#gone points to no section" in problems
    assert "missing.png does not exist" in problems and "missing.png has no alt text" in problems
    assert "../escape.png is not a file inside the report folder" in problems
    assert "</div> closes <p>" in problems
    assert "a.png" not in problems


def test_diagnose_report_is_readable(tmp_path, diagnosed):
    from quadfdd.report.build import write_diagnose_report

    fdd, diags = diagnosed
    page = write_diagnose_report(tmp_path / "rep", diags, fdd.notes())
    assert check_page(page) == []
    text = page.read_text()
    # the cards come first, one per run, each links to its run's section, coloured by the verdict
    assert text.index("class='cards'") < text.index("<nav class='toc'>") < text.index("<h2 id='verdicts'>")
    assert text.count("class='card ") == len(diags)
    assert "class='card fault'" in text
    assert "none fault" not in text
    for d in diags:
        assert f"href='#run-{d.run}-{d.label.lower()}'" in text


def test_run_charts_have_titles_labels_and_legends(diagnosed):
    _, diags = diagnosed
    d = next(d for d in diags if d.detected)
    for fig in (charts.stage_charts(d), charts.coarse_contribution_chart(d), charts.fine_contribution_chart(d)):
        assert fig.legends or any(ax.get_legend() is not None for ax in fig.axes), \
            "a chart whose colours no legend explains"
        assert_readable(fig)


def test_the_charts_draw_the_limit_the_verdict_uses_and_captions_say_only_what_is_drawn(diagnosed):
    fdd, diags = diagnosed
    d = next(d for d in diags if d.detected)
    fig = charts.stage_charts(d)
    det = d.stages["detection"]
    titles = [ax.get_title() for ax in fig.axes]
    scale = fdd.calibration_.get("scale")
    if scale is not None:  # the detection limit drawn is the calibrated one, and says so
        assert f"limit {det.t2_limit:.3g} (99 % x {scale:.2f}, budget)" in titles[0]
        assert det.t2_limit == pytest.approx(fdd.monitors_["detection"].t2_limit_ * scale)
    assert all("plain 99 %" in t for t in titles[2:] if "limit" in t)
    # the legend sits above the panels, not on them
    box = fig.legends[0].get_window_extent(fig.canvas.get_renderer())
    assert all(box.y0 >= ax.get_window_extent().y1 - 1 for ax in fig.axes)
    charts.plt.close(fig)
    caption = charts.statistics_caption(d)
    assert ("black dashed" in caption) == (charts.onset_index(d) is not None)


def test_heat_map_text_reads_on_its_cell():
    """Black or white by the WCAG contrast ratio against the cell's colour, at >= 8 pt (10 px at 90 dpi)."""
    def contrast(rgb, text):
        def lum(c):
            c = [x / 12.92 if x <= 0.03928 else ((x + 0.055) / 1.055) ** 2.4 for x in c]
            return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
        a, b = sorted((lum(rgb), lum(text)), reverse=True)
        return (a + 0.05) / (b + 0.05)

    cmap = charts.plt.get_cmap("RdYlGn")
    for v in (0.0, 0.15, 0.5, 0.85, 1.0):
        rgb = cmap(v)[:3]
        chosen = (0, 0, 0) if charts.text_colour(rgb) == "k" else (1, 1, 1)
        other = (1, 1, 1) if chosen == (0, 0, 0) else (0, 0, 0)
        assert contrast(rgb, chosen) >= contrast(rgb, other) and contrast(rgb, chosen) >= 4.5, v
    table = {m: {f: {"detection_rate": 0.5} for f in ("A", "B", "rotor:1")} for m in
             ("paper", "residual", "residual-rbc", "paper-rbc", "residual-settled", "effectiveness", "single-pca",
              "prior-residual")}
    fig = charts.rate_heatmaps(table, ("detection_rate", "channel_accuracy", "type_accuracy", "components_accuracy"),
                               "t")
    assert fig.get_size_inches()[0] * 90 <= 1100  # shown at its own size in the 1,100 px column
    sizes = [t.get_fontsize() for ax in fig.axes for t in ax.texts + ax.get_xticklabels() + ax.get_yticklabels()]
    assert sizes and min(sizes) >= 8
    charts.plt.close(fig)


def test_evaluation_tables_read_as_percentages_with_intervals():
    from quadfdd.report.evaluation import rate_rows
    from quadfdd.report.html import interval

    assert interval(0.0, [0.0, 0.45925812643990044]) == "0 % [0, 46]"
    rows = rate_rows([{"method": "paper", "fault": "healthy", "n_runs": 6, "false_alarm_rate": 0.0,
                       "false_alarm_ci95": [0.0, 0.459], "sample_alarm_rate": 0.0247},
                      {"method": "paper", "fault": "A", "n_runs": 2, "detection_rate": 1.0, "mean_delay_samples": 6.0,
                       "channel_accuracy": 0.0, "channel_chance": 1 / 3, "type_accuracy": 1.0,
                       "components_accuracy": 0.5}])
    assert rows[0]["false_alarms"] == "0 % [0, 46]" and rows[0]["sample_alarms"] == "2.5 %"
    assert rows[1]["detection"] == "100 %" and rows[1]["channel"] == "0 % (33 %)" and rows[1]["delay"] == "6.0"
    assert rows[0]["detection"] == "–"


def test_fine_chart_titles_do_not_contradict_the_strength(diagnosed):
    from types import SimpleNamespace

    weak = SimpleNamespace(alarmed=True, strength=0.3)
    assert "persistent alarm" in charts.fine_state(weak) and "leave" not in charts.fine_state(weak)
    # without a persistent alarm the mean ratio is not said (a few spikes over a tiny limit lift it far over 1)
    spiky = SimpleNamespace(alarmed=False, strength=24.9, t2=[0.2, 0.3, 3450.0, 0.1], spe=[0.0] * 4, t2_limit=1.0,
                            spe_limit=0.0)
    assert charts.fine_state(spiky) == "no persistent alarm; 1 of 4 samples over a limit, peak 3.45e+03 x limit"
    quiet = SimpleNamespace(alarmed=False, strength=0.3, t2=[0.2, 0.5], spe=[0.1, 0.1], t2_limit=1.0, spe_limit=1.0)
    assert charts.fine_state(quiet) == "no alarm; peak 0.50 x limit"


def test_a_level_named_from_its_run_means_shows_the_run_mean_shifts(diagnosed):
    """The run-mean rule names motors without a per-sample alarm: the chart shows what it named them from."""
    import copy

    _, diags = diagnosed
    d = copy.deepcopy(next(x for x in diags if x.label == "B"))
    st = d.stages["motor"]
    shift = {v: float(k) - 1.5 for k, v in enumerate(st.variables)}
    st.contributions, st.alarmed, st.run_t2, st.run_t2_limit, st.run_shift = {}, False, 40.0, 2.0, shift
    d.component_type = "motor"
    fig = charts.fine_contribution_chart(d)
    ax = fig.axes[[s for s in ("motor", "rotor") if s in d.stages].index("motor")]
    assert [p.get_height() for p in ax.patches] == list(shift.values())
    assert ax.get_ylabel() == "run-mean shift (healthy run sd)" and "run means 20 x their run-level limit" in ax.get_title()
    assert_readable(fig)
    # alarmed, named by another rule (a flight's motor rule) and nothing to explain: not "raised no alarm"
    st.alarmed, st.run_t2 = True, None
    ax = charts.fine_contribution_chart(d).axes[[s for s in ("motor", "rotor") if s in d.stages].index("motor")]
    said = " ".join(t.get_text() for t in ax.texts)
    assert "the evidence says what named the components" in said and "raised no alarm" not in said


def test_the_chart_shows_what_the_naming_rule_read(diagnosed):
    """A run rule names the components from the run means even where the stage has per-sample contributions:
    the chart shows the run rule's values then, and the contributions under the per-sample rule."""
    import copy

    _, diags = diagnosed
    d = copy.deepcopy(next(x for x in diags if x.label == "A"))
    st = d.stages["motor"]
    contrib = {v: float(k) + 1.0 for k, v in enumerate(st.variables)}
    shift = {v: 2.0 - float(k) for k, v in enumerate(st.variables)}
    run_c = {v: 3.0 * (k + 1) for k, v in enumerate(st.variables)}
    st.contributions, st.run_shift, st.run_contributions, st.run_t2, st.run_t2_limit = contrib, shift, run_c, 9.0, 3.0
    st.alarmed = True
    panel = [s for s in ("motor", "rotor") if s in d.stages].index("motor")
    heights = {}
    for naming in ("sample", "run-shift", "run-t2"):
        d.naming = naming
        fig = charts.fine_contribution_chart(d)
        ax = fig.axes[panel]
        heights[naming] = ([p.get_height() for p in ax.patches], ax.get_ylabel())
        assert_readable(fig)
    assert heights["sample"] == (list(contrib.values()), "mean contribution to T2")
    assert heights["run-shift"] == (list(shift.values()), "run-mean shift (healthy run sd)")
    assert heights["run-t2"] == ([c / 3.0 for c in run_c.values()], "contribution to the run-level T² (x its limit)")


def test_the_diagnosis_says_which_rule_named_the_components():
    """The paper's variant (`fine_rule` auto: the run-mean rule where the paper set is degenerate) and the
    residual one (per sample) record the rule each detected run was named by."""
    from quadfdd.app.reproduce import VARIANTS, variant
    from quadfdd.vehicle.params import HoverParams

    train = make_dataset(6, [], 0, samples=N, seed=31, log_rate=500)
    test = make_dataset(0, ["A", "B"], 2, samples=N, seed=32, log_rate=500)
    got = {}
    for name in ("paper", "residual"):
        fdd = variant(HoverParams(), 10, 0.0, **VARIANTS[name]).fit(train)
        got[name] = {x.naming for x in fdd.diagnose(test) if x.detected}
    assert got["residual"] == {"sample"}
    assert got["paper"] == {"run-shift"}, got


def test_evaluation_report_is_readable(tmp_path):
    from quadfdd.report.evaluation import write_evaluation_report
    from quadfdd.runs.montecarlo import evaluate

    result = evaluate(runs=1, seeds=[0], severities=(1.0,), faults=["motor:3", "A"],
                      methods=("residual", "prior-residual"), healthy_runs=2, executor="serial")
    page = write_evaluation_report(tmp_path / "ev", result)
    assert check_page(page) == []
    text = page.read_text()
    assert text.count("class='card ") == 2 and "chance" in text and "95 %" in text
    assert result.executor == "serial" and "Ran serial" in text
    table = {r["method"]: {} for r in result.pooled()}
    for r in result.pooled():
        table[r["method"]][r["fault"]] = r
    assert_readable(charts.rate_heatmaps(table, ("detection_rate", "channel_accuracy"), "t"))


def test_log_report_is_readable_and_has_contribution_charts(tmp_path):
    pytest.importorskip("pyulog")
    from quadfdd.flight.model import diagnose_log
    from quadfdd.report.flight_charts import log_chart, write_log_report

    path = fs.write_hover_ulog(tmp_path / "faulty.ulg", 11, fault_at=30.0)
    score = diagnose_log(path)
    page = write_log_report(tmp_path / "rep", [score], errors={"short.ulg": "short.ulg: too short"})
    assert check_page(page) == []
    text = page.read_text()
    assert "log0_faulty_coarse.png" in text and "log0_faulty_fine.png" in text
    # at a glance: the scored log and the one that failed; the log's own section repeats its card beside its evidence
    glance = text[:text.index("Log 1: faulty.ulg</h2>")]
    assert glance.count("class='card ") == 2 and text.count("class='card ") == 3
    assert_readable(log_chart(score))


@pytest.mark.skipif(shutil.which("chromium") is None and shutil.which("chromium-browser") is None,
                    reason="no headless Chromium on this machine")
def test_page_loads_in_headless_chromium(tmp_path, diagnosed):
    from quadfdd.report.build import write_diagnose_report

    fdd, diags = diagnosed
    page = write_diagnose_report(tmp_path / "rep", diags[:1], fdd.notes())
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    dom = subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", "--dump-dom", page.resolve().as_uri()],
                         check=False, capture_output=True, text=True, timeout=120).stdout
    assert "<nav class=\"toc\">" in dom and dom.count("<img") == page.read_text().count("<img")
