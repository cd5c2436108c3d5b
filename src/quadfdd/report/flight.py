"""Charts and the report of scored flight logs (`quadfdd log`, `quadfdd fleet`)."""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np

from quadfdd import schema
from quadfdd.report import charts
from quadfdd.report.html import img, para, table, write_report

STAGE_COLORS = {"detection": "tab:blue", "coarse": "tab:green", "motor": "tab:red", "rotor": "tab:purple"}


def log_chart(score):
    """One figure, one shared time axis: each stage's T²/limit and SPE/limit, then angles and voltages.

    The labelled fault onset is a dashed black line, each stage's first alarm an orange line.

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
        ax.axhline(1.0, color="tab:red", ls="--", lw=0.8)
        ax.set_yscale("log")
        if st.first_alarm is not None:
            ax.axvline(t[st.first_alarm], color="tab:orange", lw=1.0)
        ax.set_ylabel(stage, fontsize=8)
        ax.legend(loc="upper left", fontsize=7, ncol=2)
    ft = frame[schema.TIME].to_numpy()
    for ax, (label, cols) in zip(axes[len(stages):], signal_groups):
        for c in cols:
            ax.plot(ft, frame[c].to_numpy(), lw=0.8, label=c)
        ax.set_ylabel(label, fontsize=8)
        ax.legend(loc="upper left", fontsize=7, ncol=4)
    if score.onset_s is not None:
        for ax in axes:
            ax.axvline(score.onset_s, color="k", ls="--", lw=1.0)
    axes[-1].set_xlabel("t (s, from the log start)")
    fig.suptitle(f"{score.source}: {score.verdict}", fontsize=9)
    fig.tight_layout()
    return fig


def write_log_report(out: Path, scores, errors=None, title: str = "quadfdd log") -> Path:
    """index.html with a summary table, and per log its chart, verdict, evidence and notes; scores.json."""
    from quadfdd.io.output import report_folder, write_text

    out = report_folder(Path(out))
    sections = [("Summary", table([s.row() for s in scores]) + para(
        "false_alarm_rate: share of scored samples before the labelled onset over a detection limit; "
        "alarm_rate: the same over all scored samples; delay_s: onset to the first persistent alarm after it."))]
    if errors:
        sections.append(("Logs not scored", table([{"log": k, "error": v} for k, v in errors.items()])))
    for k, s in enumerate(scores):
        name = f"log{k}_{Path(s.source).stem}.png"
        charts.save(log_chart(s), out / name)
        inner = para(f"trained on: {s.train}; scored {s.scored_from_s:.2f}..{s.scored_to_s:.2f} s "
                     f"({s.n_scored} samples at {s.rate_hz:g} Hz); stages: {', '.join(s.stages)}")
        inner += para(s.verdict) + img(name, s.source)
        inner += "<ul>" + "".join(f"<li>{html.escape(e)}</li>" for e in s.evidence) + "</ul>"
        inner += "".join(para("note: " + n, "note") for n in s.notes)
        sections.append((s.source, inner))
    write_text(out / "scores.json", json.dumps({"scores": [s.to_dict() for s in scores],
                                                "errors": errors or {}}, indent=1))
    return write_report(out / "index.html", title, sections)
