"""The `quadfdd evaluate` report: headline cards and tables, heat maps of the rates, one HTML page."""

from __future__ import annotations

import json
from pathlib import Path

from quadfdd.core.jsonutil import envelope
from quadfdd.core.output import writes_report
from quadfdd.report import charts
from quadfdd.report.html import (
    anchor,
    card,
    cards,
    details,
    figure,
    interval,
    para,
    percent,
    table,
    terms,
    write_report,
)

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
        fa = interval(h.get("false_alarm_rate"), ci) + (" (95 %)" if ci[0] is not None else "")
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


def evaluation_line(evaluation: dict) -> str:
    """The one line `quadfdd reproduce` ends with, of its small Monte-Carlo evaluation (`evaluation`: an
    `EvaluationResult.to_dict()`): the library's default method (``residual``) beside the two baselines, each
    one's detection over the faulty runs and false alarms on the healthy ones; the report has every method."""
    from quadfdd.runs.methods import METHODS

    s = evaluation["settings"]
    heads = {h["method"]: h for h in evaluation["results"]["headline"]}
    baselines = [m for m, (kind, _) in METHODS.items() if kind != "pipeline"]
    shown = [m for m in ("residual", *baselines) if m in heads] or list(heads)[:1]
    rates = "; ".join(f"{m} detects {_pct(heads[m].get('detection_rate'))}, false alarms "
                      f"{_pct(heads[m].get('false_alarm_rate'))}" for m in shown)
    seeds = ", ".join(map(str, s.get("seeds", [])))
    return (f"Monte-Carlo evaluation ({s['runs']} runs of each of {len(s['faults'])} fault classes, "
            f"{s['healthy_runs']} healthy, seed {seeds}): {rates} ({len(heads)} methods in the report)")


def _chance(result) -> dict:
    """The channel chance level of each fault class (the same for every method)."""
    out = {}
    for r in result.pooled():
        if r["fault"] != "healthy" and r.get("channel_chance") is not None:
            out.setdefault(r["fault"], r["channel_chance"])
    return out


def evaluation_sections(out: Path, result, prefix: str = "evaluation") -> list[tuple[str, str]]:
    """Sections (heading, HTML) of an evaluation, charts written into `out`; reusable by other reports."""
    from quadfdd.runs.montecarlo import METHOD_NOTES

    s = result.settings
    notes = "".join(f"<li><b>{m}</b>: {METHOD_NOTES[m]}</li>" for m in s["methods"])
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
    pooled = rate_rows(result.pooled())
    return [(HEADLINE, intro + table(rate_rows(result.headline()), headers=HEADERS) + terms(TERMS)),
            ("Evaluation: per fault class, severities pooled",
             figure(Path(head).name, "rates by fault class (rows) and method (columns), in % of the runs; green is "
                                     "better; the channel maps give each class's chance level of guessing the channel")
             + figure(Path(fa_chart).name, "run-level false-alarm rate of each method on held-out healthy runs, "
                                           "with its 95 % interval; red dashed: the false-alarm budget")
             + details(f"the numbers behind the maps: every method and fault class ({len(pooled)} rows)",
                       table(pooled, headers=HEADERS))),
            ("Evaluation: per fault class and severity",
             details(f"every method, fault class and severity ({len(result.rows)} rows)",
                     table(rate_rows(result.rows), headers=HEADERS)) + terms(TERMS))]


#: readable column headers of the evaluation tables
HEADERS = {"method": "method", "fault": "fault class", "severity": "severity", "n_runs": "runs",
           "detection": "detection", "delay": "delay (samples)", "channel": "channel (chance)", "type": "type",
           "components": "components", "false_alarms": "false alarms [95 %]", "sample_alarms": "sample alarms"}
#: what the columns mean, under the tables
TERMS = {"detection": "share of faulty runs with a persistent alarm;",
         "channel (chance)": "first channel named is the physical one (chance of guessing it);",
         "type / components": "motor or rotor, and which ones, named right (shares of all runs);",
         "false alarms [95 %]": "share of held-out healthy runs alarmed, with its 95 % Clopper-Pearson interval;",
         "sample alarms": "share of healthy samples over a limit; –: not applicable."}


def rate_rows(rows: list[dict]) -> list[dict]:
    """Evaluation rows (`EvaluationResult.headline`, `.pooled`, `.rows`) formatted to read: percentages,
    intervals as '0 % [0, 46]', the channel beside its chance level; the columns that apply to none of
    the rows are left out."""
    out = []
    for r in rows:
        row = {k: r[k] for k in ("method", "fault", "severity") if k in r}
        if "n_runs" in r:
            row["n_runs"] = r["n_runs"]
        row["detection"] = percent(r.get("detection_rate"))
        delay = r.get("mean_delay_samples")
        row["delay"] = "–" if delay is None else f"{delay:.1f}"
        chan = r.get("channel_accuracy")
        row["channel"] = "–" if chan is None else (
            percent(chan) + (f" ({percent(r['channel_chance'])})" if r.get("channel_chance") is not None else ""))
        row["type"] = percent(r.get("type_accuracy"))
        row["components"] = percent(r.get("components_accuracy"))
        row["false_alarms"] = interval(r.get("false_alarm_rate"), r.get("false_alarm_ci95"))
        row["sample_alarms"] = percent(r.get("sample_alarm_rate"), 1)
        out.append(row)
    used = [k for k in dict.fromkeys(k for row in out for k in row)
            if any(row.get(k) not in ("–", None) for row in out)]
    return [{k: row.get(k) for k in used} for row in out]


@writes_report("--out")
def write_evaluation_report(out: Path, result) -> Path:
    """Write `out/evaluation.json`, the charts and `out/index.html`; returns the page's path."""
    from quadfdd.core.output import report_folder, write_text

    out = report_folder(Path(out), "--out")
    write_text(out / "evaluation.json", json.dumps(envelope("evaluate", result.to_dict()), indent=1))
    return write_report(out / "index.html", "quadfdd evaluate", evaluation_sections(out, result),
                        summary="<h2>At a glance</h2>" + evaluation_cards(result))
