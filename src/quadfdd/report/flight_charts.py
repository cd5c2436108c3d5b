"""Charts and the report of scored flight logs (`quadfdd log`, `quadfdd fleet`)."""

from __future__ import annotations

import html
import json
import re
import textwrap
from pathlib import Path

import numpy as np

from quadfdd.core import schema
from quadfdd.core.jsonutil import envelope, error_entry
from quadfdd.core.output import printable, writes_report
from quadfdd.flight.scoring.notes import grouped
from quadfdd.report import charts
from quadfdd.report.html import anchor, card, cards, figure, para, table, write_report

STAGE_COLORS = {"detection": "tab:blue", "coarse": "tab:green", "motor": "tab:red", "rotor": "tab:purple"}


RULE_COLORS = {"fast": "tab:orange", "slow": "tab:purple", "motor": "tab:red", "loss of control": "k"}


def log_chart(score):
    """The evidence of one log on one time axis: the detection statistic over the limit the verdict used,
    each motor's stage variable against its healthy band (the named motors highlighted), and the logged
    angles. Alarm episodes are shaded by rule; a labelled onset is a dashed black line.

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = charts.plt
    ev = score.evidence_series or {"t": np.asarray(score.diagnosis.t), "fast": None, "slow": None, "motor": {}}
    t = np.asarray(ev["t"], dtype=float)
    groups = {}
    for name, (values, band) in ev["motor"].items():
        groups.setdefault(name.rstrip("0123456789"), []).append((int(name[len(name.rstrip("0123456789")):]),
                                                                 values, band))
    titles = {"r_trim": "each motor's trim loss (commands against the healthy pattern)",
              "r_eff": "each motor's effectiveness loss (recursive estimate)"}
    n = 1 + len(groups) + 1
    fig, axes = plt.subplots(n, 1, sharex=True, figsize=(charts.MAX_WIDTH_IN, 1.9 * n + 0.8), squeeze=False)
    axes = axes[:, 0]
    ax = axes[0]
    if ev["fast"] is not None and len(t):
        ax.plot(t, np.maximum(ev["fast"], 1e-3), lw=0.8, color="tab:blue", label="statistic / calibrated limit")
        if ev["slow"] is not None:
            ax.plot(t, np.maximum(np.asarray(ev["slow"], dtype=float), 1e-3), lw=1.2, color="k",
                    label="5 s mean / its limit")
        if ev.get("motor_mean") is not None:
            ax.plot(t, np.maximum(np.asarray(ev["motor_mean"], dtype=float), 1e-3), lw=1.2, color="tab:red",
                    label=f"motor stage's mean / its limit (99 % x {ev['motor_limit']:.1f})")
        labelled = False
        for motor, mean in sorted((ev.get("motor_means") or {}).items()):
            hot = motor in set(score.components)
            label = f"motor {motor}'s loss mean / its limit" if hot else (
                None if labelled else "the other motors' loss means / their limits")
            labelled |= not hot
            ax.plot(t, np.maximum(np.asarray(mean, dtype=float), 1e-3), lw=1.2 if hot else 0.6,
                    color="tab:red" if hot else "0.6", label=label)
        ax.axhline(1.0, color="tab:red", ls="--", lw=0.8,
                   label=f"the limits the verdict used (fast: 99 % x {ev['fast_scale']:.1f})")
        ax.set_yscale("log")
    ax.set_title("the rules: each statistic over the limit the verdict used (an alarm where it stays above 1)",
                 fontsize=8)
    ax.set_ylabel("x limit", fontsize=8)
    named = set(score.components)
    for ax, (prefix, items) in zip(axes[1:], groups.items()):
        for motor, values, band in sorted(items):
            hot = motor in named
            ax.plot(t, np.asarray(values) / max(band, 1e-12), lw=1.6 if hot else 0.7,
                    color="tab:red" if hot else "0.55", label=f"motor {motor}" + (" (named)" if hot else ""))
        ax.axhline(1.0, color="0.3", ls=":", lw=0.8, label="healthy band's top (mean + 3 std):\na reference; the "
                                                            "motor rule's\nlimit is in the top panel")
        ax.set_title(titles.get(prefix, prefix), fontsize=8)
        ax.set_ylabel("x healthy band", fontsize=8)
    ax = axes[-1]
    frame = score.frame
    errors = frame is not None and all(r in frame for r in schema.REFS)
    if frame is not None and len(frame):
        for c, ref in zip(schema.ANGLES, schema.REFS):
            y = frame[c].to_numpy() - (frame[ref].to_numpy() if errors else 0.0)
            ax.plot(frame[schema.TIME].to_numpy(), np.degrees(y), lw=0.8, label=f"{c} − setpoint" if errors else c)
    ax.set_title("attitude error, angle − setpoint (deg)" if errors else "logged attitude (deg)", fontsize=8)
    ax.set_ylabel("deg", fontsize=8)
    for ax in axes:
        for e in score.episodes:
            stop = e.stop_s if e.stop_s is not None else (t[-1] if len(t) else e.start_s)
            ax.axvspan(e.start_s, max(stop, e.start_s + 1e-3), color=RULE_COLORS.get(e.rule, "0.5"),
                       alpha=0.15, lw=0)
        if score.onset_s is not None:
            ax.axvline(score.onset_s, color="k", ls="--", lw=1.0, label="labelled onset")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    axes[-1].set_xlabel("t (s, from the log start); shaded: alarm episodes (orange fast, purple slow, red motor)")
    title = textwrap.fill(printable(f"{score.source}: {score.verdict}"), 110)  # a file name need not be UTF-8
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig


def score_status(score) -> str:
    """The verdict status of a scored log ("fault", "no fault", "inconclusive")."""
    diag = score.diagnosis
    status = getattr(diag, "status", "") if diag is not None else ""
    return status or ("fault" if score.detected else "no fault")


#: a summary card's reason longer than this is cut at a clause's end (the whole reason is in the log's section)
CARD_REASON_CHARS = 120


def first_clause(text: str, limit: int = CARD_REASON_CHARS) -> str:
    """`text`, or its first clauses up to `limit` characters and an ellipsis when it is longer."""
    if len(text) <= limit:
        return text
    cut = max(text.rfind(sep, 0, limit) for sep in ("; ", ". ", ": ", ", "))
    return (text[:cut] if cut >= limit // 3 else text[:limit].rstrip()) + " …"


def log_card(score, href: str = "") -> str:
    """The verdict card of one log: verdict, channel, components, delay (and false alarms before a labelled onset)."""
    status = score_status(score)
    fields = {"channel": "/".join(score.channels) if score.detected and score.channels else "-",
              "components": (", ".join(score.component_names) or "none named") if score.detected else "-",
              "first alarm": "none" if score.first_alarm_s is None else f"{score.first_alarm_s:.2f} s"}
    if score.onset_s is not None:
        fields["onset"] = f"{score.onset_s:.2f} s"
        fields["delay"] = "not detected after the onset" if score.delay_s is None else f"{score.delay_s:.2f} s"
        if score.pre_onset_alarm_share is not None:
            fields["alarms before onset"] = f"{100 * score.pre_onset_alarm_share:.1f} % of samples"
    if status == "inconclusive" and score.diagnosis is not None:
        reason = str(score.diagnosis.reason)
        fields["why"] = first_clause(reason) if href else reason  # the summary's card: the whole in its section
    fields["outside the envelope"] = f"{100 * score.outside_share:.0f} % of the airborne samples"
    if score.repaired_share:
        fields["repaired by the reader"] = f"{100 * score.repaired_share:.0f} %"
    return card(status, status, fields, title=Path(score.source).name, href=href)


#: readable headers of the per-log summary (`LogScore.row`), and the columns a terminal shows without --wide
SUMMARY_HEADERS = {"log": "log", "verdict": "verdict", "motors": "motors", "rule": "first rule",
                   "first_alarm_s": "first alarm (s)", "onset_s": "onset (s)", "delay_s": "delay (s)",
                   "scored_s": "scored (s)", "pre_onset_alarm_share": "over limit before onset",
                   "outside": "outside envelope", "alarm_rate": "over detection limit", "type": "type"}
SUMMARY_NARROW = ("log", "verdict", "motors", "rule", "first_alarm_s", "onset_s", "delay_s", "scored_s")


@writes_report()
def write_log_report(out: Path, scores, errors=None, title: str = "quadfdd log") -> Path:
    """index.html with verdict cards, a summary table, and per log its charts, verdict, evidence and notes;
    scores.json."""
    from quadfdd.core.output import report_folder, write_text
    from quadfdd.report.build import CHART_CAPTIONS

    out = report_folder(Path(out))
    # the notes every log shares (the model's), once at the top; each log keeps its own
    shared = [n for n in dict.fromkeys(n for s in scores for n in s.notes) if all(n in s.notes for s in scores)]
    sections = [("Notes", "".join(f"<p>{group}</p><ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in notes)
                                  + "</ul>" for group, notes in grouped(shared)))] if shared else []
    sections += [("Summary", table([s.row() for s in scores], headers=SUMMARY_HEADERS) + para(
        "over limit before onset: share of scored samples before the labelled onset over the detection limit; "
        "over detection limit: the same over all scored samples (a fault found by the motor rule or a loss of "
        "control can leave it at 0); delay: onset to the first alarm episode after it; first rule: the rule of "
        "the first episode (fast, slow, motor, loss of control); outside envelope: airborne samples outside the "
        "model's operating envelope (not scored)."))]
    if errors:
        sections.append(("Logs not scored", table([{"log": k, "error": v} for k, v in errors.items()])))
    items = []
    for k, s in enumerate(scores):
        stem = re.sub(r"[^A-Za-z0-9_.-]", "_", Path(s.source).stem).lstrip(".")
        name = f"log{k}_{stem}.png"
        charts.save(log_chart(s), out / name)
        heading = f"Log {k + 1}: {s.source}"
        evidence = "<ul>" + "".join(f"<li>{html.escape(e)}</li>" for e in s.evidence) + "</ul>"
        inner = ("<div class='cards'>" + log_card(s) + f"<div style='flex:1 1 20em'><b>evidence</b>{evidence}</div>"
                 "</div>")
        inner += para(f"trained on: {s.train}; scored {s.scored_from_s:.2f}..{s.scored_to_s:.2f} s "
                      f"({s.n_scored} samples at {s.rate_hz:g} Hz); stages: {', '.join(s.stages)}")
        caption = (f"{Path(s.source).name}: the detection statistic over the limit the verdict used (red dashed)"
                   + (", each motor's stage variable against its healthy band (the named motor in red)"
                      if s.evidence_series and s.evidence_series["motor"] else "")
                   + ", the attitude error; shaded: alarm episodes"
                   + ("; dashed black: the labelled onset" if s.onset_s is not None else ""))
        inner += para(s.verdict) + figure(name, caption)
        diag = s.diagnosis
        if diag is not None and s.detected:
            if "coarse" in diag.stages:
                cname = f"log{k}_{stem}_coarse.png"
                charts.save(charts.coarse_contribution_chart(diag), out / cname)
                inner += figure(cname, f"{Path(s.source).name}: {CHART_CAPTIONS['coarse']}")
            if any(st in diag.stages for st in ("motor", "rotor")):
                fname = f"log{k}_{stem}_fine.png"
                charts.save(charts.fine_contribution_chart(diag), out / fname)
                inner += figure(fname, f"{Path(s.source).name}: {CHART_CAPTIONS['fine']}")
        own = [n for n in s.notes if n not in shared]
        inner += "".join(para(f"note ({group}): " + n, "note") for group, notes in grouped(own) for n in notes)
        items.append(log_card(s, anchor(heading)))
        sections.append((heading, inner))
    failed = "".join(card("not scored", "inconclusive", {"why": v}, title=Path(k).name, href=anchor("Logs not scored"))
                     for k, v in (errors or {}).items())
    write_text(out / "scores.json", json.dumps(envelope("log", [s.to_dict() for s in scores], key="logs",
                                                        errors=[error_entry(k, v) for k, v in (errors or {}).items()]),
                                               indent=1))
    return write_report(out / "index.html", title, sections,
                        summary="<h2>At a glance</h2>" + cards(items + ([failed] if failed else [])))
