"""Assemble reports from results: the `reproduce` report (and the pieces others reuse)."""

from __future__ import annotations

import re
from pathlib import Path

from quadfdd.report import charts
from quadfdd.report.html import img, para, table, write_report


def representative(diags, label):
    """The first run with this label."""
    return next((d for d in diags if d.label == label), None)


def run_charts(out: Path, prefix: str, diag) -> list[str]:
    """Control charts and contribution charts of one run; returns the file names."""
    # a run id is data: keep only safe characters, so no id can name a file outside `out`
    prefix = re.sub(r"[^A-Za-z0-9_.-]", "_", prefix).lstrip(".")
    names = []
    names.append(charts.save(charts.stage_charts(diag), out / f"{prefix}_statistics.png"))
    if diag.detected:
        names.append(charts.save(charts.coarse_contribution_chart(diag), out / f"{prefix}_coarse.png"))
        names.append(charts.save(charts.fine_contribution_chart(diag), out / f"{prefix}_fine.png"))
    return [Path(n).name for n in names]


def write_reproduce_report(out: Path, summary: dict, results: dict, evaluation=None) -> Path:
    from quadfdd.diagnosis.reproduce import PAPER_VERDICTS, verdict_rows

    rows = verdict_rows(summary)
    sections = [("Verdicts", para(
        "Held-out runs of the paper's experiment (15 healthy training runs; 15 healthy, 12 Fault A and 12 "
        "Fault B test runs of 155 samples at 50 Hz). 'paper' uses the paper's fine-level variables (motor "
        "voltages; rotor gyroscopic torques and per-rotor momenta), 'residual' the per-actuator residuals "
        "(drive residual; rotor-speed residual). Accuracies are shares of all runs of the group; the channel "
        "is right when the first candidate is one the faulty motors act on.") + table(rows))]
    paper_rows = []
    for fault, exp in PAPER_VERDICTS.items():
        for variant, groups in summary["results"].items():
            s = groups.get(fault)
            if s:
                paper_rows.append({"fault": fault, "fine level": variant, "paper channel": exp["channel"],
                                   "found top channel": s["top_channel"], "physics (angle offsets)": s["physics_channel"],
                                   "channel by type": s.get("channel_by_type", {}),
                                   "paper type": exp["component_type"], "found type acc": s["type_accuracy"],
                                   "paper components": exp["components"], "found component acc": s["components_accuracy"]})
    sections.append(("The paper's verdicts beside this simulation", para(
        "Where the columns disagree, physics of the simulator disagrees with the paper's charts: see the README "
        "for why (a symmetric loss on the front and back rotors disturbs yaw through drag before roll; the "
        "loop re-balances terminal voltages so that they alone cannot name two faulty motors).") + table(paper_rows)))
    if summary.get("hybrid_model"):
        sections.append(("Hybrid model (paper Table 3, as found here)", table(summary["hybrid_model"]["terms"])
                         + para(summary["hybrid_model"].get("note", ""))))
    for variant, (fdd, diags) in results.items():
        inner = ""
        for label in ("healthy", "A", "B"):
            d = representative(diags, label)
            if d is None:
                continue
            inner += f"<h3>{label}: run {d.run}</h3>" + para(d.verdict())
            inner += "<ul>" + "".join(f"<li>{e}</li>" for e in d.evidence) + "</ul>"
            inner += "".join(img(n, f"{variant} {label}") for n in run_charts(out, f"{variant}_{label}", d))
        sections.append((f"Charts, {variant} fine level", inner))
    if evaluation is not None:
        from quadfdd.report.evaluation import evaluation_sections

        sections += evaluation_sections(out, evaluation)
    return write_report(out / "index.html", "quadfdd: reproducing Wang et al. (2016)", sections)


def write_diagnose_report(out: Path, diags, notes=()) -> Path:
    """A report of `quadfdd diagnose`: notes (e.g. stages absent for want of data), a verdict table
    and the charts of every run (up to 50)."""
    import json

    from quadfdd.io.output import report_folder, write_text

    out = report_folder(out)
    rows = [{"run": d.run, "label": d.label, "verdict": d.verdict(), "first alarm": d.first_alarm} for d in diags]
    sections = [("Verdicts", "".join(para(n, "note") for n in notes) + table(rows))]
    for d in diags[:50]:
        inner = "<ul>" + "".join(f"<li>{e}</li>" for e in d.evidence) + "</ul>"
        inner += "".join(img(n) for n in run_charts(out, f"run{d.run}", d))
        sections.append((f"run {d.run}", inner))
    write_text(out / "diagnoses.json", json.dumps([d.to_dict() for d in diags]))
    return write_report(out / "index.html", "quadfdd diagnose", sections)
