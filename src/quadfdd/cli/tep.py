"""Command line of the monitoring package: ``quadfdd tep``. Heavy imports stay inside commands."""

from __future__ import annotations

from pathlib import Path

import click

from quadfdd.cli.defaults import Default
from quadfdd.core.jsonutil import dumps

EVALUATE_TEP = "quadfdd.monitoring.tep_benchmark:evaluate_tep"


@click.command("tep")
@click.argument("data_dir", type=click.Path(path_type=Path))
@click.option("--components", "-k", default=Default(EVALUATE_TEP, "n_components"), show_default=True,
              type=click.IntRange(min=1), help="Principal components kept.")
@click.option("--alpha", default=Default(EVALUATE_TEP, "alpha"), show_default=True,
              type=click.FloatRange(0, 1, min_open=True, max_open=True), help="Confidence level of the control limits.")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
def tep(data_dir: Path, components: int, alpha: float, as_json: bool):
    """Benchmark PCA monitoring on the Tennessee Eastman data in DATA_DIR (Braatz files).

    Fits on d00.dat, tests on d00_te.dat ... d21_te.dat (fault after sample 160) and prints per
    fault the T² and SPE detection rates after onset, false-alarm rates before onset, and the
    variable with the largest mean SPE contribution over the SPE alarms after onset.
    """
    from quadfdd.data.tep_data import load_tep
    from quadfdd.monitoring.tep_benchmark import evaluate_tep

    data = load_tep(data_dir)
    result = evaluate_tep(data, n_components=components, alpha=alpha)
    top = top_spe_contributors(result, data)
    if as_json:
        doc = result.to_dict()
        for row in doc["faults"]:
            row["top_spe_contribution"] = top[int(row["fault"])]
        click.echo(dumps("tep", {"results": doc}))
        return
    m = result.monitor
    click.echo(f"PCA on {m.n_features_in_} variables, {m.n_samples_fit_} training samples, "
               f"{m.n_components_} components, limits at {100 * alpha:g} %: "
               f"T² {m.t2_limit_:.2f} (new-observation F), SPE {m.spe_limit_:.2f} "
               "(Jackson-Mudholkar)")
    frame = result.to_frame()
    click.echo(f"{'fault':>8} {'T² det %':>9} {'SPE det %':>10} {'T² FAR %':>9} {'SPE FAR %':>10}  top SPE contribution")
    for fault, row in frame.iterrows():
        click.echo(f"{row['name']:>8} {100 * row['t2_detection']:9.1f} "
                   f"{100 * row['spe_detection']:10.1f} {100 * row['t2_false_alarm']:9.1f} "
                   f"{100 * row['spe_false_alarm']:10.1f}  {top[int(fault)] or '-'}")
    click.echo("top SPE contribution: the variable with the largest mean share of SPE (complete decomposition, "
               "e_j²) over the samples after onset whose SPE exceeds its limit")


def top_spe_contributors(result, data) -> dict[int, str | None]:
    """Per test set, the variable with the largest mean SPE contribution over its SPE alarms after onset.

    The complete decomposition (each variable's squared residual e_j², summing to SPE) is averaged over
    the alarmed samples; a test set without SPE alarms after onset has none (None).
    """
    monitor, top = result.monitor, {}
    for fault in result.faults:
        after = data.test[int(fault)].iloc[data.onset:]
        alarmed = after[monitor.alarms(after)["spe"].to_numpy()]
        if alarmed.empty:
            top[int(fault)] = None
            continue
        mean = monitor.contributions(alarmed, statistic="spe", method="complete").mean()
        top[int(fault)] = str(mean.idxmax())
    return top
