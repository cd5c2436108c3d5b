"""Charts of a diagnosis: control charts with limits (paper Figs. 4-11 style) and contribution bars."""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from quadfdd.fdd.variables import TYPE_LABELS, channel_of, type_of
from quadfdd.monitoring.limits import limit_ratio

#: axes titles at a fixed height: matplotlib's automatic placement (clearing decorations above the axes,
#: which these charts have none of) measured every tick label again and took a third of each savefig
TITLE_Y = 1.0

SHORT_TITLES = {"detection": "detection", "coarse": "coarse diagnosis", "motor": "fine: motors", "rotor": "fine: rotors"}
STAGE_TITLES = {"detection": "coarse detection (primary variables)", "coarse": "coarse diagnosis",
                "motor": "fine level: motors", "rotor": "fine level: rotors"}


def onset_index(diag) -> int | None:
    """Sample index of the labelled fault onset (first alarm minus the delay), None when not after the start."""
    if diag.first_alarm is None or diag.delay is None:
        return None
    k = int(diag.first_alarm) - int(diag.delay)
    return k if k > 0 else None


def limit_scale(diag) -> float | None:
    """The factor the run-level false-alarm budget scaled the detection limits by (None: plain α-limits)."""
    import re

    for line in diag.evidence:
        found = re.match(r"budget: detection limits scaled by ([0-9.eE+-]+)", line)
        if found:
            return float(found.group(1))
    return None


def limit_label(stage: str, limit: float, scale: float | None) -> str:
    """The legend entry of the limit a stage's verdict uses: plain 99 %, or scaled for the budget."""
    if stage == "detection" and scale is not None:
        return f"limit {limit:.3g} (99 % x {scale:.2f}, budget)"
    return f"limit {limit:.3g} (plain 99 %)"


def stage_charts(diag, stages=("detection", "coarse", "motor", "rotor")):
    """T² and SPE against the limits the verdict used for each stage of one run; returns the figure.

    Blue: the statistic; red dashed: the limit its alarms are counted against (the detection stage's
    scaled to the false-alarm budget when the model is calibrated, said in the legend); orange: the
    stage's first persistent alarm; black dashed: the labelled fault onset (when it is after the
    run's start). One legend above the charts, off the data.
    """
    from matplotlib.lines import Line2D

    stages = [s for s in stages if s in diag.stages]
    # one time axis per column (sharex): its tick labels under the bottom row only
    fig, axes = plt.subplots(len(stages), 2, figsize=(10, 2.2 * len(stages) + 1.3), squeeze=False, sharex="col")
    t = np.asarray(diag.t) if diag.t else None
    onset = onset_index(diag)
    scale = limit_scale(diag)
    drawn = {"statistic": False, "alarm": False, "onset": False}
    for row, stage in zip(axes, stages):
        st = diag.stages[stage]
        for ax, name, values, limit in ((row[0], "T²", st.t2, st.t2_limit), (row[1], "SPE", st.spe, st.spe_limit)):
            x = t if t is not None and len(t) == len(values) else np.arange(len(values))
            ax.plot(x, values, lw=0.9, color="tab:blue")
            drawn["statistic"] = drawn["statistic"] or len(values) > 0
            if limit > 0:
                ax.axhline(limit, color="tab:red", ls="--", lw=1)
            elif name == "SPE":
                ax.text(0.5, 0.5, "all components kept: no residual space, no SPE", ha="center",
                        transform=ax.transAxes, fontsize=8, color="gray")
            if st.first_alarm is not None:
                ax.axvline(x[st.first_alarm], color="tab:orange", lw=0.8)
                drawn["alarm"] = True
            if onset is not None and onset < len(x):
                ax.axvline(x[onset], color="k", ls="--", lw=0.8)
                drawn["onset"] = True
            title = f"{name}, {SHORT_TITLES.get(stage, stage)}"
            ax.set_title(title + (f": {limit_label(stage, limit, scale)}" if limit > 0 else ""), fontsize=9, y=TITLE_Y)
            ax.set_ylabel(f"{name} (dimensionless)", fontsize=8)
            ax.tick_params(labelsize=8)
            if len(values):
                ax.set_yscale("log" if np.nanmax(values) > 50 * max(limit, 1e-12) else "linear")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)" if t is not None else "sample")
    handles = [Line2D([], [], color="tab:blue", lw=0.9, label="statistic"),
               Line2D([], [], color="tab:red", ls="--", lw=1, label="limit its alarms count against")]
    if drawn["alarm"]:
        handles.append(Line2D([], [], color="tab:orange", lw=0.8, label="first persistent alarm"))
    if drawn["onset"]:
        handles.append(Line2D([], [], color="k", ls="--", lw=0.8, label="labelled fault onset"))
    fig.legend(handles=handles, loc="upper center", ncol=len(handles), fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, 1 - 0.42 / fig.get_size_inches()[1]))
    fig.suptitle(f"run {diag.run} ({diag.label or 'unlabelled'}): {diag.verdict()}", fontsize=10)
    fixed_layout(fig, len(stages), 2, top=1.0, gap=0.6)
    return fig


def statistics_caption(diag) -> str:
    """The caption of `stage_charts` for this run: only what is drawn."""
    scale = limit_scale(diag)
    parts = ["T² and SPE of every stage (blue) against the limit the verdict counts alarms against (red dashed: "
             + (f"the detection stage's 99 % limits scaled by {scale:.2f} to the false-alarm budget, the other "
                "stages' plain 99 % limits" if scale is not None else "the plain 99 % limits") + ")"]
    if any(s.first_alarm is not None for s in diag.stages.values()):
        parts.append("orange: a stage's first persistent alarm")
    if onset_index(diag) is not None:
        parts.append("black dashed: the labelled fault onset")
    parts.append("an alarm needs a stretch of consecutive samples over the limit, so a lone spike above it is none")
    return "; ".join(parts)


def fixed_layout(fig, rows: int, cols: int, top: float = 0.5, bottom: float = 0.5, gap: float = 0.5,
                 left: float = 0.8, right: float = 0.15, col_gap: float = 0.85) -> None:
    """Margins and gaps in inches for a regular grid of axes: what `tight_layout` would find for these
    charts, without drawing every label once more to measure it (about a third of a chart's time)."""
    width, height = fig.get_size_inches()
    axes_h = (height - top - bottom - (rows - 1) * gap) / rows
    axes_w = (width - left - right - (cols - 1) * col_gap) / cols
    fig.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height, top=1 - top / height,
                        hspace=gap / axes_h, wspace=col_gap / axes_w)


def _highlight_legend(ax, chosen: str, other: str, fig=None) -> None:
    """The red / grey key above `ax`, or at the top right of `fig` (clear of two-line axes titles)."""
    from matplotlib.patches import Patch

    handles = [Patch(color="tab:red", label=chosen), Patch(color="tab:gray", label=other)]
    if fig is not None:
        fig.legend(handles=handles, loc="upper right", ncol=2, fontsize=8, frameon=False)
        return
    ax.legend(handles=handles, loc="lower right", bbox_to_anchor=(1.0, 1.08), ncol=2, fontsize=8, frameon=False)


def coarse_contribution_chart(diag):
    """Contributions of the coarse diagnosis per variable type and channel (paper Figs. 12 style).

    Red: the channel each variable type ranks first; grey: the others.
    """
    st = diag.stages.get("coarse")
    fig, axes = plt.subplots(1, 3, figsize=(10, 3.3))
    chans = ["roll", "pitch", "yaw"]
    for ax, typ in zip(axes, TYPE_LABELS):
        vals = [sum(v for k, v in (st.contributions if st else {}).items() if type_of(k) == typ and channel_of(k) == ch)
                for ch in chans]
        colors = ["tab:red" if diag.channel_by_type.get(typ) == ch else "tab:gray" for ch in chans]
        ax.bar(chans, vals, color=colors)
        ax.set_title(TYPE_LABELS[typ], fontsize=9, y=TITLE_Y)
        ax.set_xlabel("channel", fontsize=8)
        ax.set_ylabel(f"mean |contribution| to {st.statistic.upper() if st else '-'}", fontsize=8)
    _highlight_legend(axes[-1], "ranked first", "other channels")
    fig.suptitle(f"{_run_title(diag)}: coarse contributions -> {'/'.join(diag.channels) or '-'}", fontsize=10)
    fixed_layout(fig, 1, 3, top=0.85, bottom=0.5, left=0.7, col_gap=0.75)
    return fig


def fine_state(st) -> str:
    """How a fine-level stage stands, in words that do not contradict its strength.

    Without a persistent alarm the mean ratio says little (a few spikes over a tiny SPE limit can lift
    it far above 1): the samples over a limit and the peak are said instead.
    """
    if st.alarmed:
        return f"persistent alarm; mean {st.strength:.1f} x limit from its first alarm on"
    ratio = limit_ratio(st.t2, st.spe, st.t2_limit, st.spe_limit)
    over = int(np.count_nonzero(ratio > 1))
    if not over:
        return "no alarm" + (f"; peak {ratio.max():.2f} x limit" if ratio.size else "")
    return f"no persistent alarm; {over} of {ratio.size} samples over a limit, peak {ratio.max():.3g} x limit"


def _fine_values(naming: str, st) -> tuple[dict, str, bool]:
    """(values per variable, their axis label or "" for the per-sample contributions, whether they are run
    means) of one fine stage `st`, as the rule `naming` read them (`fine_contribution_chart`)."""
    has_run = st.run_t2 is not None and bool(st.run_t2_limit)
    if naming == "run-t2" and has_run and st.run_contributions:
        return ({v: c / st.run_t2_limit for v, c in st.run_contributions.items()},
                "contribution to the run-level T² (x its limit)", True)
    if bool(st.run_shift) and has_run and (naming == "run-shift" or (not st.contributions and st.run_alarmed)):
        return st.run_shift, "run-mean shift (healthy run sd)", True
    return st.contributions, "", False


def fine_contribution_chart(diag):
    """Contributions of the fine-level monitors per variable (paper Figs. 13 style).

    Red: the level (motor or rotor) the diagnosis chose; grey: a level it did not choose. Each level shows
    what the rule that named the components read (`Diagnosis.naming`): the per-sample contributions from
    its first alarm, or, for a run-mean rule, each variable's run-mean shift (``run-shift``) or its
    contribution to the run-level T² over that limit (``run-t2``). A level whose run means alone are over
    their run-level limit (no per-sample alarm to explain) shows its run-mean shifts whatever the rule.
    """
    stages = [s for s in ("motor", "rotor") if s in diag.stages]
    fig, axes = plt.subplots(1, max(len(stages), 1), figsize=(10, 3.6), squeeze=False)
    for ax, stage in zip(axes[0], stages):
        st = diag.stages[stage]
        names = st.variables
        vals, label, by_run = _fine_values(diag.naming, st)
        ax.bar(range(len(names)), [vals.get(v, 0.0) for v in names],
               color="tab:red" if stage == diag.component_type else "tab:gray")
        ax.set_xticks(range(len(names)), names, rotation=45, fontsize=8)
        run = f"run means {st.run_t2 / st.run_t2_limit:.3g} x their run-level limit\n" if by_run else ""
        # a panel is half the figure wide: its state wrapped to what fits over it
        ax.set_title(f"{STAGE_TITLES[stage]}\n{run}{textwrap.fill(f'({fine_state(st)})', 60)}", fontsize=8, y=TITLE_Y)
        ax.set_ylabel(label or f"mean contribution to {st.statistic.upper()}", fontsize=8)
        ax.set_xlabel(f"{stage}-level variable (per {stage})", fontsize=8)
        if by_run:
            ax.axhline(0.0, color="black", lw=0.6)
        elif not st.contributions:
            empty = ("no contributions in the explained window: the evidence says what named the components"
                     if st.alarmed else "no contributions: this level raised no alarm")
            ax.text(0.5, 0.5, empty, ha="center", va="center", transform=ax.transAxes, fontsize=8, color="gray")
    if not stages:
        axes[0][0].text(0.5, 0.5, "no fine-level monitor in this model", ha="center", transform=axes[0][0].transAxes)
        axes[0][0].set_title("fine level", fontsize=9, y=TITLE_Y)
    else:
        _highlight_legend(axes[0][-1], "level chosen", "level not chosen", fig=fig)
    kind = "no actuator fault isolated" if diag.component_type == "none" else f"{diag.component_type} level"
    # the title from the left, the key (top right) clear of it
    fig.suptitle(f"{_run_title(diag)}: {kind} -> {', '.join(diag.component_names) or 'no component named'}",
                 fontsize=10, x=0.01, ha="left")
    fig.tight_layout(rect=(0.01, 0, 1, 0.9))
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
        ax.set_xticks(np.arange(len(faults)) + w * (len(methods) - 1) / 2, faults, rotation=45, fontsize=8)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("share of runs", fontsize=8)
        ax.set_title(metric.replace("_", " "), fontsize=9, y=TITLE_Y)
    handles, names = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, names, loc="center right", fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 0.9, 1))
    return fig


def rate_heatmaps(table: dict, metrics, title: str, chance: dict | None = None):
    """One heat map per metric (two per row) of rates by fault class (rows) and method (columns).

    `table[method][fault][metric]` is a share in [0, 1] or None (the method cannot answer: "N/A" on
    white). `chance[fault]`, when given, is written beside the class name of the channel metrics.
    """
    methods = list(table)
    faults = list(dict.fromkeys(f for m in methods for f in table[m]))
    ncols = min(2, len(metrics))
    nrows = -(-len(metrics) // ncols)
    # sized for the page's 1,100 px column at 90 dpi, so the cells' 8 pt (10 px) text is not scaled down
    width = min(MAX_WIDTH_IN, ncols * (0.38 * len(methods) + 2.3) + 1.0)
    fig, axes = plt.subplots(nrows, ncols, figsize=(width, nrows * (0.3 * len(faults) + 1.9) + 0.6),
                             squeeze=False, layout="constrained")
    cmap = plt.get_cmap("RdYlGn")
    image = None
    for ax, metric in zip(axes.flat, metrics):
        grid = np.array([[np.nan if table[m].get(f, {}).get(metric) is None else table[m][f][metric]
                          for m in methods] for f in faults], dtype=float)
        image = ax.imshow(grid, vmin=0, vmax=1, cmap=cmap, aspect="auto")
        for i in range(len(faults)):
            for j in range(len(methods)):
                v = grid[i, j]
                ax.text(j, i, "N/A" if np.isnan(v) else f"{100 * v:.0f}", ha="center", va="center", fontsize=8,
                        color="0.35" if np.isnan(v) else text_colour(cmap(v)))
        ax.set_xticks(range(len(methods)), methods, rotation=45, ha="right", fontsize=8)
        rows = [f"{f} (chance {100 * chance[f]:.0f})" if chance and metric.startswith("channel") and
                chance.get(f) is not None else f for f in faults]
        ax.set_yticks(range(len(faults)), rows, fontsize=8)
        ax.set_ylabel("fault class", fontsize=8)
        ax.set_xlabel("method", fontsize=8)
        ax.set_title(f"{metric.replace('_', ' ')} (% of runs)", fontsize=9, y=TITLE_Y)
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    cbar = fig.colorbar(image, ax=axes, shrink=0.6)
    cbar.set_label("share of runs (N/A: the method cannot answer)", fontsize=8)
    fig.suptitle(title, fontsize=10)
    return fig


#: the widest chart (in): 1,080 px at 90 dpi, inside the page's 1,100 px column
MAX_WIDTH_IN = 12.0


def text_colour(rgba) -> str:
    """Black or white, whichever reads better on a cell of colour `rgba` (WCAG relative luminance)."""
    def linear(c):
        return c / 12.92 if c <= 0.03928 else ((c + 0.055) / 1.055) ** 2.4

    r, g, b = (linear(c) for c in rgba[:3])
    luminance = 0.2126 * r + 0.7152 * g + 0.0722 * b
    # the contrast ratio against black is (L + 0.05) / 0.05, against white 1.05 / (L + 0.05): take the larger
    return "k" if (luminance + 0.05) / 0.05 >= 1.05 / (luminance + 0.05) else "w"


def interval_bars(values: dict, intervals: dict, title: str, ylabel: str, budget: float | None = None):
    """One bar per key with its interval as an error bar; a dashed line at `budget` when given."""
    names = list(values)
    v = np.array([np.nan if values[n] is None else values[n] for n in names], dtype=float)
    lo = np.array([intervals.get(n, (x, x))[0] if intervals.get(n) else x for n, x in zip(names, v)], dtype=float)
    hi = np.array([intervals.get(n, (x, x))[1] if intervals.get(n) else x for n, x in zip(names, v)], dtype=float)
    fig, ax = plt.subplots(figsize=(max(5.5, 0.7 * len(names) + 3.5), 3.2))
    ax.bar(range(len(names)), v, color="tab:blue", label="observed")
    ax.errorbar(range(len(names)), v, yerr=[np.clip(v - lo, 0, None), np.clip(hi - v, 0, None)], fmt="none",
                ecolor="k", capsize=3, lw=1, label="95 % interval")
    if budget is not None:
        ax.axhline(budget, color="tab:red", ls="--", lw=1, label=f"budget {budget:g}")
    ax.set_xticks(range(len(names)), names, rotation=45, ha="right", fontsize=8)
    ax.set_ylim(0, max(1.0, float(np.nanmax(hi)) if np.isfinite(hi).any() else 1.0) * 1.05)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.set_xlabel("method", fontsize=8)
    ax.set_title(title, fontsize=9, y=TITLE_Y)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)  # beside the bars, off them
    fig.tight_layout()
    return fig


#: the widest chart (in): at the 90 dpi of `save` it is shown at its own size in an 800 px window, so its
#: 8 pt text stays 10 px (`quadfdd.report.check.CHART_TEXT_PX`)
MAX_WIDTH_IN = 8.6


def save(fig, path) -> str:
    """Save a figure and close it; returns the file name. A figure wider than `MAX_WIDTH_IN` is narrowed to
    it (its height in proportion, its text at its size): every chart reads in an 800 px column."""
    from quadfdd.core.output import atomic_write

    width, height = fig.get_size_inches()
    if width > MAX_WIDTH_IN:
        fig.set_size_inches(MAX_WIDTH_IN, height * max(MAX_WIDTH_IN / width, 0.8))
    try:
        with atomic_write(path) as tmp:
            kind = Path(path).suffix[1:] or "png"
            # the fastest zlib level: the files are 1 % larger, the charts draw faster
            fig.savefig(tmp, dpi=90, format=kind, **({"pil_kwargs": {"compress_level": 1}} if kind == "png" else {}))
    finally:
        plt.close(fig)
    return str(path)


def _run_title(diag) -> str:
    """"run 3 (A)" for a simulated run, the log's name for a flight (its run id is a name, its label None)."""
    if isinstance(diag.run, str):
        return diag.run
    return f"run {diag.run} ({diag.label or 'unlabelled'})"
