"""The `quadfdd evaluate` report: headline cards and tables, heat maps of the rates, one HTML page."""

from __future__ import annotations

import json
from pathlib import Path

from quadfdd.io.output import writes_report
from quadfdd.report import charts
from quadfdd.report.html import anchor, card, cards, figure, para, table, write_report

ISOLATION = ("detection_rate", "channel_accuracy", "type_accuracy", "components_accuracy")
HEADLINE = "Evaluation: headline (mean over fault classes)"


def _pct(v) -> str:
    return "N/A" if v is None else f"{100 * v:.0f} %"


def evaluation_cards(result) -> str:
    """One card per method: detection, channel accuracy beside its chance level, false alarms with their 95 %
    interval; each links to the headline table."""
    budget = result.settings.get("false_alarm_rate")
    items = []
    for h in result.headline():
        ci = h.get("false_alarm_ci95") or (None, None)
        fa = _pct(h.get("false_alarm_rate"))
        if ci[0] is not None:
            fa += f" (95 %: {100 * ci[0]:.0f}-{100 * ci[1]:.0f} %)"
        fields = {"channel": f"{_pct(h.get('channel_accuracy'))} (chance {_pct(h.get('channel_chance'))})",
                  "type": _pct(h.get("type_accuracy")), "components": _pct(h.get("components_accuracy")),
                  "delay": "N/A" if h.get("mean_delay_samples") is None else f"{h['mean_delay_samples']:.1f} samples",
                  "false alarms": fa}
        # a method over its false-alarm budget (lower end of the interval above it) reads as a warning
        over = budget is not None and ci[0] is not None and ci[0] > budget
        items.append(card(f"detects {_pct(h.get('detection_rate'))}", "inconclusive" if over else "",
                          fields, title=h["method"], href=anchor(HEADLINE)))
    return cards(items, legend=False) + para(
        "Cards: detection rate over the faulty runs; channel accuracy beside the chance level of guessing among "
        "the three channels; false-alarm rate on held-out healthy runs with its 95 % interval (amber edge: the "
        "interval lies above the false-alarm budget).", "note")


def _chance(result) -> dict:
    """The channel chance level of each fault class (the same for every method)."""
    out = {}
    for r in result.pooled():
        if r["fault"] != "healthy" and r.get("channel_chance") is not None:
            out.setdefault(r["fault"], r["channel_chance"])
    return out


def evaluation_sections(out: Path, result, prefix: str = "evaluation") -> list[tuple[str, str]]:
    """Sections (heading, HTML) of an evaluation, charts written into `out`; reusable by other reports."""
    s = result.settings
    notes = "".join(f"<li><b>{m}</b>: {result.to_dict()['method_notes'][m]}</li>" for m in s["methods"])
    intro = para(
        f"Monte-Carlo over {s['n_seeds']} seed(s), severities {', '.join(map(str, s['severities']))} (multiples of "
        f"each fault's default size), {s['runs']} test run(s) per seed, fault class and severity, "
        f"{s['healthy_runs']} held-out healthy run(s) per seed, every method fitted on the same {s['train_runs']} "
        "healthy training runs of each seed. Accuracies are shares of all runs (undetected runs count as wrong); "
        "N/A: the method cannot answer." + (f" Ran {result.executor}, {result.elapsed_s:.0f} s." if result.executor
                                            else "")) + f"<ul>{notes}</ul>"
    table_: dict = {}
    for r in result.pooled():
        if r["fault"] != "healthy":
            table_.setdefault(r["method"], {})[r["fault"]] = r
    head = charts.save(charts.rate_heatmaps(table_, ISOLATION, f"Monte-Carlo evaluation, severities pooled "
                                            f"({s['n_seeds']} seed(s))", chance=_chance(result)),
                       out / f"{prefix}_pooled.png")
    healthy = {r["method"]: r for r in result.pooled() if r["fault"] == "healthy"}
    fa_chart = charts.save(charts.interval_bars(
        {m: r.get("false_alarm_rate") for m, r in healthy.items()},
        {m: r.get("false_alarm_ci95") for m, r in healthy.items()},
        f"false alarms on {s['healthy_runs'] * s['n_seeds']} held-out healthy runs", "share of healthy runs alarmed",
        budget=s.get("false_alarm_rate")), out / f"{prefix}_false_alarms.png")
    return [(HEADLINE, intro + table(result.headline())),
            ("Evaluation: per fault class, severities pooled",
             figure(Path(head).name, "rates by fault class (rows) and method (columns), in % of the runs; green is "
                                     "better; channel rows give the chance level of guessing the channel")
             + figure(Path(fa_chart).name, "run-level false-alarm rate of each method on held-out healthy runs, "
                                           "with its 95 % interval; red dashed: the false-alarm budget")
             + table(result.pooled())),
            ("Evaluation: per fault class and severity", table(result.rows))]


@writes_report("--out")
def write_evaluation_report(out: Path, result) -> Path:
    """Write `out/evaluation.json`, the charts and `out/index.html`; returns the page's path."""
    from quadfdd.io.output import report_folder, write_text

    out = report_folder(Path(out), "--out")
    write_text(out / "evaluation.json", json.dumps(result.to_dict(), indent=1))
    return write_report(out / "index.html", "quadfdd evaluate", evaluation_sections(out, result),
                        summary="<h2>At a glance</h2>" + evaluation_cards(result))
