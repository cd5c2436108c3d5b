"""Charts of a diagnosis: control charts with limits (paper Figs. 4-11 style) and contribution bars."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on servers / CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from quadfdd.diagnosis.variables import TYPE_LABELS, channel_of, type_of  # noqa: E402

STAGE_TITLES = {"detection": "coarse detection (primary variables)", "coarse": "coarse diagnosis",
                "motor": "fine level: motors", "rotor": "fine level: rotors"}


def stage_charts(diag, stages=("detection", "coarse", "motor", "rotor")):
    """T² and SPE against their limits for each stage of one run; returns the figure."""
    stages = [s for s in stages if s in diag.stages]
    fig, axes = plt.subplots(len(stages), 2, figsize=(10, 2.2 * len(stages) + 0.6), squeeze=False)
    t = np.asarray(diag.t) if diag.t else None
    for row, stage in zip(axes, stages):
        st = diag.stages[stage]
        for ax, name, values, limit in ((row[0], "T²", st.t2, st.t2_limit), (row[1], "SPE", st.spe, st.spe_limit)):
            x = t if t is not None and len(t) == len(values) else np.arange(len(values))
            ax.plot(x, values, lw=0.9, color="tab:blue")
            if limit > 0:
                ax.axhline(limit, color="tab:red", ls="--", lw=1, label=f"99 % limit {limit:.3g}")
                ax.legend(loc="upper right", fontsize=7)
            elif name == "SPE":
                ax.text(0.5, 0.5, "all components kept: no residual space, no SPE", ha="center",
                        transform=ax.transAxes, fontsize=8, color="gray")
            if st.first_alarm is not None:
                ax.axvline(x[st.first_alarm], color="tab:orange", lw=0.8)
            ax.set_title(f"{name}: {STAGE_TITLES.get(stage, stage)}", fontsize=9)
            ax.set_yscale("log" if np.nanmax(values) > 50 * max(limit, 1e-12) else "linear")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)" if t is not None else "sample")
    fig.suptitle(f"run {diag.run} ({diag.label or 'unlabelled'}): {diag.verdict()}", fontsize=10)
    fig.tight_layout()
    return fig


def coarse_contribution_chart(diag):
    """Contributions of the coarse diagnosis per variable type and channel (paper Figs. 12 style)."""
    st = diag.stages.get("coarse")
    fig, axes = plt.subplots(1, 3, figsize=(10, 2.8))
    chans = ["roll", "pitch", "yaw"]
    for ax, typ in zip(axes, TYPE_LABELS):
        vals = [sum(v for k, v in (st.contributions if st else {}).items() if type_of(k) == typ and channel_of(k) == ch)
                for ch in chans]
        colors = ["tab:red" if diag.channel_by_type.get(typ) == ch else "tab:gray" for ch in chans]
        ax.bar(chans, vals, color=colors)
        ax.set_title(TYPE_LABELS[typ], fontsize=9)
    axes[0].set_ylabel(f"mean |contribution| ({st.statistic.upper() if st else '-'})")
    fig.suptitle(f"run {diag.run} ({diag.label}): coarse contributions -> {'/'.join(diag.channels) or '-'}", fontsize=10)
    fig.tight_layout()
    return fig


def fine_contribution_chart(diag):
    """Contributions of the fine-level monitors per variable (paper Figs. 13 style)."""
    stages = [s for s in ("motor", "rotor") if s in diag.stages]
    fig, axes = plt.subplots(1, max(len(stages), 1), figsize=(10, 2.8), squeeze=False)
    for ax, stage in zip(axes[0], stages):
        st = diag.stages[stage]
        names = st.variables
        vals = [st.contributions.get(v, 0.0) for v in names]
        ax.bar(range(len(names)), vals, color="tab:red" if stage == diag.component_type else "tab:gray")
        ax.set_xticks(range(len(names)), names, rotation=45, fontsize=7)
        state = "out of limits" if st.alarmed else "inside limits"
        ax.set_title(f"{STAGE_TITLES[stage]} ({state}, {st.strength:.1f} x limit)", fontsize=9)
    fig.suptitle(f"run {diag.run} ({diag.label}): {diag.component_type} -> {', '.join(diag.component_names) or '-'}",
                 fontsize=10)
    fig.tight_layout()
    return fig


def rate_bars(table: dict, metrics, title: str):
    """Grouped bars of rates: table[method][fault][metric] in [0, 1]."""
    methods = list(table)
    faults = sorted({f for m in methods for f in table[m]})
    fig, axes = plt.subplots(1, len(metrics), figsize=(4 * len(metrics), 3.2), squeeze=False)
    w = 0.8 / max(len(methods), 1)
    for ax, metric in zip(axes[0], metrics):
        for k, m in enumerate(methods):
            vals = [table[m].get(f, {}).get(metric) for f in faults]
            ax.bar(np.arange(len(faults)) + k * w, [np.nan if v is None else v for v in vals], w, label=m)
        ax.set_xticks(np.arange(len(faults)) + w * (len(methods) - 1) / 2, faults, rotation=45, fontsize=7)
        ax.set_ylim(0, 1.05)
        ax.set_title(metric.replace("_", " "), fontsize=9)
    handles, names = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, names, loc="center right", fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 0.9, 1))
    return fig


def save(fig, path) -> str:
    """Save a figure and close it; returns the file name."""
    from quadfdd.io.output import atomic_write

    try:
        with atomic_write(path) as tmp:
            fig.savefig(tmp, dpi=90, format=Path(path).suffix[1:] or "png")
    finally:
        plt.close(fig)
    return str(path)
