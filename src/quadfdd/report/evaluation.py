"""The `quadfdd evaluate` report: headline and per-severity tables, rate charts, one HTML page."""

from __future__ import annotations

import json
from pathlib import Path

from quadfdd.report import charts
from quadfdd.report.html import img, para, table, write_report

ISOLATION = ("detection_rate", "channel_accuracy", "type_accuracy", "components_accuracy")


def evaluation_sections(out: Path, result, prefix: str = "evaluation") -> list[tuple[str, str]]:
    """Sections (heading, HTML) of an evaluation, charts written into `out`; reusable by other reports."""
    s = result.settings
    notes = "".join(f"<li><b>{m}</b>: {result.to_dict()['method_notes'][m]}</li>" for m in s["methods"])
    intro = para(
        f"Monte-Carlo over {s['n_seeds']} seed(s), severities {', '.join(map(str, s['severities']))} (multiples of "
        f"each fault's default size), {s['runs']} test run(s) per seed, fault class and severity, "
        f"{s['healthy_runs']} held-out healthy run(s) per seed, every method fitted on the same {s['train_runs']} "
        "healthy training runs of each seed. Accuracies are shares of all runs (undetected runs count as wrong); "
        "empty cells: the method cannot answer (N/A).") + f"<ul>{notes}</ul>"
    head = charts.save(result.plot(ISOLATION), out / f"{prefix}_pooled.png")
    fa = {r["method"]: {"healthy": r} for r in result.pooled() if r["fault"] == "healthy"}
    fa_chart = charts.save(charts.rate_bars(fa, ("false_alarm_rate", "sample_alarm_rate"),
                                            "held-out healthy runs"), out / f"{prefix}_false_alarms.png")
    return [("Evaluation: headline (mean over fault classes)", intro + table(result.headline())),
            ("Evaluation: per fault class, severities pooled", img(Path(head).name) + img(Path(fa_chart).name)
             + table(result.pooled())),
            ("Evaluation: per fault class and severity", table(result.rows))]


def write_evaluation_report(out: Path, result) -> Path:
    """Write `out/evaluation.json`, the charts and `out/index.html`; returns the page's path."""
    from quadfdd.io.output import report_folder, write_text

    out = report_folder(Path(out), "--out")
    write_text(out / "evaluation.json", json.dumps(result.to_dict(), indent=1))
    return write_report(out / "index.html", "quadfdd evaluate", evaluation_sections(out, result))
