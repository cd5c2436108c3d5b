"""Assemble reports from results: the `reproduce` report (and the pieces others reuse)."""

from __future__ import annotations

import html
import re
from pathlib import Path

from quadfdd.core.output import writes_report
from quadfdd.report import drawing
from quadfdd.report.html import anchor, card, cards, details, figure, para, table, terms, write_report


def representative(diags, label):
    """The first run with this label."""
    return next((d for d in diags if d.label == label), None)


#: caption of each chart kind of one run
CHART_CAPTIONS = {
    "statistics": "T² and SPE of every stage (blue) against the limit the verdict counts alarms against (red dashed)",
    "coarse": "coarse contributions per variable type and channel; red: the channel the type ranks first",
    "fine": ("fine-level contributions per variable (a level with no per-sample alarm to explain, whose run means "
             "are over their run-level limit: each variable's run-mean shift); red: the level (motor or rotor) "
             "chosen, grey: the other"),
}


def captioned_charts(out: Path, prefix: str, diag) -> list[tuple[str, str]]:
    """(file name, caption) of the control and contribution charts of one run, written into `out`."""
    jobs = chart_jobs(out, prefix, diag)
    for job in jobs:
        drawing.draw(job)
    from quadfdd.report.charts import statistics_caption

    return [(path.name, statistics_caption(diag) if kind == "statistics" else CHART_CAPTIONS[kind])
            for kind, _, path in jobs]


def chart_jobs(out: Path, prefix: str, diag) -> list[tuple]:
    """The (kind, diagnosis, path) of each chart of one run: its statistics, and its contributions when
    it is detected."""
    # a run id is data: keep only safe characters, so no id can name a file outside `out`
    prefix = re.sub(r"[^A-Za-z0-9_.-]", "_", prefix).lstrip(".")
    kinds = ["statistics"] if diag.stages else []  # a run refused as too short has no statistics
    if diag.detected and "coarse" in diag.stages:
        kinds.append("coarse")
    if diag.detected and any(s in diag.stages for s in ("motor", "rotor")):
        kinds.append("fine")
    return [(kind, diag, out / f"{prefix}_{kind}.png") for kind in kinds]


def status_of(diag) -> str:
    """The verdict status of a diagnosis ("fault", "no fault", "inconclusive")."""
    return diag.status or ("fault" if diag.detected else "no fault")


def delay_text(diag) -> str:
    """The detection delay in samples (and seconds when the run has times)."""
    if diag.delay is None:
        return "not detected"
    t = diag.t
    if t and len(t) > 1 and diag.first_alarm is not None:
        dt = (t[-1] - t[0]) / (len(t) - 1)
        return f"{diag.delay} samples ({diag.delay * dt:.2f} s)"
    return f"{diag.delay} samples"


def diagnosis_card(diag, title: str, href: str = "") -> str:
    """The verdict card of one run: verdict, label, channel, components, delay."""
    status = status_of(diag)
    fields = {"label": diag.label or "unlabelled",
              "channel": "/".join(diag.channels) if diag.detected else "-",
              "components": (", ".join(diag.component_names) or "none named") if diag.detected else "-",
              "delay": delay_text(diag)}
    if status == "inconclusive":
        fields["why"] = diag.reason
    return card(status, status, fields, title=title, href=href)


def run_section(out: Path, prefix: str, diag, heading_note: str = "") -> str:
    """The HTML of one run's section: verdict, evidence, charts with captions."""
    inner = para(("" if not heading_note else heading_note + ": ") + diag.verdict())
    inner += "<ul>" + "".join(f"<li>{html.escape(e)}</li>" for e in diag.evidence) + "</ul>"
    inner += "".join(figure(n, f"run {diag.run}: {cap}") for n, cap in captioned_charts(out, prefix, diag))
    return inner


def write_reproduce_report(out: Path, summary: dict, results: dict, evaluation=None) -> Path:
    """The `reproduce` report: verdict tables, the paper's verdicts beside them, Table 3 and the charted runs.

    `evaluation` is an `EvaluationResult`, a future of one (an evaluation still running in the
    background: the runs' charts are drawn first), or None.
    """
    rows = verdict_rows(summary)
    sections = [("Verdicts", para(
        "Held-out runs of the paper's experiment (15 healthy training runs; 15 healthy, 12 Fault A and 12 "
        "Fault B test runs of 155 samples at 50 Hz). 'paper' uses the paper's fine-level variables (motor "
        "voltages; rotor gyroscopic torques and per-rotor momenta) with the secondary variables of the hybrid "
        "model fitted on the training runs, 'paper-physics' the same with the physics formulas' secondary "
        "variables (no run charts), 'residual' the per-actuator residuals "
        "(drive residual; rotor-speed residual). Accuracies are shares of all runs of the group; the channel "
        "is right when the first candidate is the true channel: the axis whose mean fault torque, in units of "
        "its healthy variability, is largest (the README's physical truth; the chance column is that of a "
        "guess).") + table(rows))]
    paper_rows = []
    for fault, exp in summary["paper_verdicts"].items():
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
        "paper's motor voltages, read as the commanded ones, name the two weak drives from their run means).") + table(paper_rows)))
    if summary.get("over_seeds"):
        n = summary["over_seeds"][0]["seeds"]
        sections.append((f"Over seeds 0..{n - 1}", para(
            f"The same experiment on seeds 0..{n - 1}: every run of every seed pooled, the 95 % Clopper–Pearson "
            "interval, and the range of the per-seed rates (how far another seed moves the single-seed verdicts "
            "above).") + table(seed_table(summary["over_seeds"]))))
    if summary.get("figures"):
        sections.append(("The paper's figures, one row each", para(
            "Each of the paper's Figs. 4–23 as a claim, and the share of this seed's runs of the 'paper' variant "
            "that agree with it (95 % interval); ✓ at 90 % or more, and for every ✗ the physical reason with its "
            "number. The README's table is the same over ten seeds (benchmarks/paper_figures.py).")
            + table(summary["figures"])))
    if summary.get("hybrid_model"):
        sections.append(("Hybrid model (paper Table 3, as found here)", table3(summary["hybrid_model"])))
    run_cards = []
    for variant, (fdd, diags) in results.items():
        for label in ("healthy", "A", "B"):
            d = representative(diags, label)
            if d is None:
                continue
            heading = f"Run {d.run} ({label}), {variant} fine level"
            run_cards.append(diagnosis_card(d, f"{variant} fine level, {label}: run {d.run}", anchor(heading)))
            sections.append((heading, run_section(out, f"{variant}_{label}", d)))
    head = "<h2>At a glance</h2>" + para(
        "One card per charted run: the first run of each group (healthy, Fault A, Fault B) for each fine-level "
        "variable set. Click a card for the run's evidence and charts.") + cards(run_cards)
    if hasattr(evaluation, "result"):  # a future: the runs' charts above were drawn while it ran
        evaluation = evaluation.result()
    if evaluation is not None:
        from quadfdd.report.evaluation import evaluation_cards, evaluation_sections

        head += para("The small Monte-Carlo evaluation, per method (means over the fault classes):") + \
            evaluation_cards(evaluation)
        sections += evaluation_sections(out, evaluation)
    return write_report(out / "index.html", "quadfdd: reproducing Wang et al. (2016)", sections, summary=head)


#: Table 3's columns at a glance, and those behind each choice (one click away)
TABLE3_MAIN = ("term", "channel", "effect", "nonlinearity", "dynamic", "analytic", "selected", "paper_method",
               "agrees", "fit error")
TABLE3_WHY = ("term", "static R2", "ARX R2", "memory gap", "analytic because", "method", "entries changed",
              "paper entries")
TABLE3_HEADERS = {"nonlinearity": "nonlin.", "selected": "selector", "paper_method": "paper's", "agrees": "same",
                  "fit error": "fit err.", "static R2": "static R²", "ARX R2": "ARX R²", "method": "fitted",
                  "entries changed": "entries", "paper entries": "paper's entries"}
TABLE3_TERMS = {"nonlin.": "nonlinearity degree on the closed loop (0 linear, 1 none of the output linear);",
                "dynamic / analytic": "measured on the training runs;",
                "selector / paper's / same": "the method the fuzzy selector chose, the paper's, and whether they agree;",
                "fit err.": "relative RMS error of the term model on the training runs."}


def table3(hybrid: dict) -> str:
    """The hybrid model's Table 3: the choice per term at a glance, the measurements behind it in a fold."""
    rows = hybrid["terms"]
    return (table(rows, TABLE3_MAIN, TABLE3_HEADERS) + terms(TABLE3_TERMS)
            + details("why each method: the dynamic and closed-form tests, the entries of A and B",
                      table(rows, TABLE3_WHY, TABLE3_HEADERS))
            + para(hybrid.get("note", ""), "note"))


@writes_report()
def write_diagnose_report(out: Path, diags, notes=(), series: bool = False) -> Path:
    """A report of `quadfdd diagnose`: verdict cards, notes (e.g. stages absent for want of data), a
    verdict table and the charts of every run (up to 50); diagnoses.json (the per-sample series when
    `series`)."""
    import json

    from quadfdd.core.jsonutil import envelope
    from quadfdd.core.output import report_folder, write_text

    out = report_folder(out)
    rows = [{"run": d.run, "label": d.label, "verdict": d.verdict(), "first alarm (sample)": d.first_alarm}
            for d in diags]
    sections = [("Verdicts", "".join(para(n, "note") for n in notes) + table(rows))]
    run_cards = []
    for d in diags[:50]:
        heading = f"Run {d.run}" + (f" ({d.label})" if d.label else "")
        run_cards.append(diagnosis_card(d, heading, anchor(heading)))
        sections.append((heading, run_section(out, f"run{d.run}", d)))
    more = para(f"The first 50 of {len(diags)} runs are charted; all are in the table and diagnoses.json.",
                "note") if len(diags) > 50 else ""
    write_text(out / "diagnoses.json",
               json.dumps(envelope("diagnose", [d.to_dict(series=series) for d in diags], key="runs")))
    return write_report(out / "index.html", "quadfdd diagnose", sections,
                        summary="<h2>At a glance</h2>" + cards(run_cards) + more)


#: the printed column of each rate
SEED_COLUMNS = {"false_alarm": "false_alarm", "detection": "detection", "channel_accuracy": "channel acc",
                "components_accuracy": "components acc"}


def seed_table(rows, narrow: bool = False) -> list[dict]:
    """`quadfdd.app.reproduce.seed_spread`'s rows as printed (report, README): '0.01 [0.00, 0.05] (seeds
    0.00-0.07)'. `narrow` (the terminal without --wide): the interval without the per-seed range, and one
    'detected' column (false alarms on the healthy group, detections on the faulty ones)."""
    out = []
    for r in rows:
        row = {"fine level": r["variant"], "group": r["group"], "seeds": r["seeds"], "runs": r["runs"]}
        for key, column in SEED_COLUMNS.items():
            if key in r:
                v = r[key]
                text = f"{v['rate']:.2f} [{v['low']:.2f}, {v['high']:.2f}]"
                if narrow:
                    row["detected [95 %]" if key in ("false_alarm", "detection") else column] = text
                else:
                    row[column] = text + f" (seeds {v['seed_min']:.2f}-{v['seed_max']:.2f})"
        if r["group"] != "healthy":
            delay = r.get("mean_delay_samples")
            row["delay" if narrow else "delay (samples)"] = None if delay is None else f"{delay:.1f}"
        out.append(row)
    return out


#: the columns of `verdict_rows` a terminal shows without --wide, and their shorter headers there
VERDICT_NARROW = ("fine level", "group", "runs", "detected", "delay (samples)", "channel acc", "chance", "type acc",
                  "component acc")
VERDICT_HEADERS = {"delay (samples)": "delay"}


def verdict_rows(summary: dict) -> list[dict]:
    """One row per (variant, fault group) for the printed table and the report."""
    rows = []
    for variant, groups in summary["results"].items():
        for fault, s in groups.items():
            row = {"fine level": variant, "group": fault, "runs": s["n_runs"],
                   "detected": s["detection_rate"], "sample alarms": s["sample_alarm_rate"]}
            if "expected" in s:
                row.update({"delay (samples)": s["mean_delay_samples"], "top channel": _top(s["top_channel"]),
                            "largest angle offset": _top(s["physics_channel"]), "true channel": _top(s.get("true_channel")),
                            "channel acc": s["channel_accuracy"], "chance": s.get("channel_chance"),
                            "type acc": s["type_accuracy"], "component acc": s["components_accuracy"]})
            rows.append(row)
    return rows


def _top(counts):
    if not counts:
        return None
    return ", ".join(f"{k} {v}" for k, v in counts.items())
