"""Charts and the report of scored flight logs (`quadfdd log`, `quadfdd fleet`)."""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

import numpy as np

from quadfdd import schema
from quadfdd.io.output import printable, writes_report
from quadfdd.report import charts
from quadfdd.report.html import anchor, card, cards, figure, para, table, write_report

STAGE_COLORS = {"detection": "tab:blue", "coarse": "tab:green", "motor": "tab:red", "rotor": "tab:purple"}


def log_chart(score):
    """One figure, one shared time axis: each stage's T²/limit and SPE/limit, then angles and voltages.

    Each stage's T² and SPE are divided by their limits, so the red dashed line at 1 is every limit
    (the detection stage's slow mean, black, by its own); the labelled fault onset is a dashed black
    line, each stage's first alarm an orange line.

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = charts.plt
    diag = score.diagnosis
    t = np.asarray(diag.t, dtype=float)
    stages = [s for s in ("detection", "coarse", "motor", "rotor") if s in diag.stages]
    frame = score.frame
    signal_groups = [("angles (rad)", schema.ANGLES), ("motor voltages (V)", [c for c in frame.columns
                                                                              if c[:1] == "V" and c[1:].isdigit()])]
    n = len(stages) + len(signal_groups)
    fig, axes = plt.subplots(n, 1, sharex=True, figsize=(10, 1.7 * n + 0.8), squeeze=False)
    axes = axes[:, 0]
    for ax, stage in zip(axes, stages):
        st = diag.stages[stage]
        ax.plot(t, np.asarray(st.t2) / st.t2_limit, lw=0.8, color=STAGE_COLORS[stage], label="T²/limit")
        if st.spe_limit > 0:
            ax.plot(t, np.asarray(st.spe) / st.spe_limit, lw=0.8, color="gray", label="SPE/limit")
        if getattr(st, "slow", None) is not None and st.slow_limit:
            # the slow mean over its own limit, on the same "1 = limit" scale
            ax.plot(t, np.asarray(st.slow, dtype=float) / st.slow_limit, lw=1.2, color="k", label="slow mean/limit")
        ax.axhline(1.0, color="tab:red", ls="--", lw=0.8, label="limit")
        ax.set_yscale("log")
        if st.first_alarm is not None:
            ax.axvline(t[st.first_alarm], color="tab:orange", lw=1.0, label="first alarm")
        if score.onset_s is not None:
            ax.axvline(score.onset_s, color="k", ls="--", lw=1.0, label="fault onset")
        ax.set_ylabel(f"{stage}\n(x limit)", fontsize=8)
        ax.set_title(f"{charts.STAGE_TITLES.get(stage, stage)}: statistics over their limits", fontsize=8)
        ax.legend(loc="upper left", fontsize=7, ncol=5)
    ft = frame[schema.TIME].to_numpy()
    for ax, (label, cols) in zip(axes[len(stages):], signal_groups):
        for c in cols:
            ax.plot(ft, frame[c].to_numpy(), lw=0.8, label=c)
        if score.onset_s is not None:
            ax.axvline(score.onset_s, color="k", ls="--", lw=1.0, label="fault onset")
        ax.set_ylabel(label, fontsize=8)
        ax.set_title(f"logged {label.split(' (')[0]}", fontsize=8)
        if cols:
            ax.legend(loc="upper left", fontsize=7, ncol=5)
    axes[-1].set_xlabel("t (s, from the log start)")
    fig.suptitle(printable(f"{score.source}: {score.verdict}"), fontsize=9)  # a file name need not be UTF-8
    fig.tight_layout()
    return fig


def score_status(score) -> str:
    """The verdict status of a scored log ("fault", "no fault", "inconclusive")."""
    diag = score.diagnosis
    status = getattr(diag, "status", "") if diag is not None else ""
    return status or ("fault" if score.detected else "no fault")


def log_card(score, href: str = "") -> str:
    """The verdict card of one log: verdict, channel, components, delay (and false alarms before a labelled onset)."""
    status = score_status(score)
    fields = {"channel": "/".join(score.channels) if score.detected and score.channels else "-",
              "components": (", ".join(score.component_names) or "none named") if score.detected else "-",
              "first alarm": "none" if score.first_alarm_s is None else f"{score.first_alarm_s:.2f} s"}
    if score.onset_s is not None:
        fields["onset"] = f"{score.onset_s:.2f} s"
        fields["delay"] = "not detected after the onset" if score.delay_s is None else f"{score.delay_s:.2f} s"
        if score.false_alarm_rate is not None:
            fields["alarms before onset"] = f"{100 * score.false_alarm_rate:.1f} % of samples"
    if status == "inconclusive" and score.diagnosis is not None:
        fields["why"] = score.diagnosis.reason
    return card(status, status, fields, title=Path(score.source).name, href=href)


@writes_report()
def write_log_report(out: Path, scores, errors=None, title: str = "quadfdd log") -> Path:
    """index.html with verdict cards, a summary table, and per log its charts, verdict, evidence and notes;
    scores.json."""
    from quadfdd.io.output import report_folder, write_text
    from quadfdd.report.build import CHART_CAPTIONS

    out = report_folder(Path(out))
    sections = [("Summary", table([s.row() for s in scores]) + para(
        "false_alarm_rate: share of scored samples before the labelled onset over a detection limit; "
        "alarm_rate: the same over all scored samples; delay_s: onset to the first persistent alarm after it."))]
    if errors:
        sections.append(("Logs not scored", table([{"log": k, "error": v} for k, v in errors.items()])))
    items = []
    for k, s in enumerate(scores):
        stem = re.sub(r"[^A-Za-z0-9_.-]", "_", Path(s.source).stem).lstrip(".")
        name = f"log{k}_{stem}.png"
        charts.save(log_chart(s), out / name)
        inner = para(f"trained on: {s.train}; scored {s.scored_from_s:.2f}..{s.scored_to_s:.2f} s "
                     f"({s.n_scored} samples at {s.rate_hz:g} Hz); stages: {', '.join(s.stages)}")
        inner += para(s.verdict) + figure(name, f"{Path(s.source).name}: every stage's T² and SPE over their limits "
                                                "(red dashed: the limit), first alarms (orange), the labelled onset "
                                                "(black dashed), and the logged angles and motor voltages")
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
        inner += "<ul>" + "".join(f"<li>{html.escape(e)}</li>" for e in s.evidence) + "</ul>"
        inner += "".join(para("note: " + n, "note") for n in s.notes)
        heading = f"Log {k + 1}: {s.source}"
        items.append(log_card(s, anchor(heading)))
        sections.append((heading, inner))
    failed = "".join(card("not scored", "inconclusive", {"why": v}, title=Path(k).name, href=anchor("Logs not scored"))
                     for k, v in (errors or {}).items())
    write_text(out / "scores.json", json.dumps({"scores": [s.to_dict() for s in scores],
                                                "errors": errors or {}}, indent=1))
    return write_report(out / "index.html", title, sections,
                        summary="<h2>At a glance</h2>" + cards(items + ([failed] if failed else [])))
