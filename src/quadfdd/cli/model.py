"""`quadfdd model`: the paper's Table 3 as this project finds it."""

from __future__ import annotations

import click

from quadfdd.cli.defaults import Default
from quadfdd.cli.table import print_table
from quadfdd.core import progress as show
from quadfdd.core.jsonutil import dumps

MAKE_DATASET = "quadfdd.plant.experiment:make_dataset"
HYBRID = "quadfdd.model.hybrid.hybrid_model:HybridModel"


@click.command("model")
@click.option("--json", "as_json", is_flag=True, help="Print the table (and A_hybrid, B_hybrid) as JSON.")
@click.option("--sweep", "sweep", type=click.IntRange(1, 30), default=Default(HYBRID, "sweep"),
              show_default=True, help="N: measure each term's nonlinearity on an N x N amplitude-frequency grid.")
@click.option("--runs", type=click.IntRange(1, 200), default=Default(MAKE_DATASET, "healthy_runs"), show_default=True,
              help="Healthy training runs to simulate (3.08 s each at 500 Hz).")
@click.option("--seed", type=click.IntRange(min=0), default=Default(MAKE_DATASET, "seed"), show_default=True,
              help="Seed of the simulated training runs.")
@click.option("--lag-terms", type=click.Choice(["auto", "on", "off"]),
              default=Default(HYBRID, "lag_terms", cli=lambda v: {True: "on", False: "off"}.get(v, v)), show_default=True,
              help="The aerodynamic torques' motor lag (not in the paper): auto keeps each channel's lag term when a "
                   "held-out test on the training runs shows the lag; on / off force it.")
@show.verbosity_options
def model_command(as_json, sweep, runs, seed, lag_terms):
    """Fit the hybrid model on simulated healthy runs and print Table 3: each term, its nonlinearity
    degree, its measured characteristics (dynamic, analytic), the method the fuzzy selector chose,
    the method fitted and the paper's choice beside it."""
    from quadfdd.model.hybrid.characteristics import ANALYTIC_MIN_R2, DYNAMIC_THRESHOLD
    from quadfdd.model.hybrid.hybrid_model import HybridModel
    from quadfdd.plant.experiment import make_dataset

    show.step(f"simulating {runs} healthy training run(s) at 500 Hz")
    train = make_dataset(runs, [], 0, samples=1541, seed=seed, log_rate=500.0)
    show.step(f"fitting the hybrid model: every term's nonlinearity over a {sweep} x {sweep} sweep (about half a "
              "minute)")
    model = HybridModel(sweep=sweep, lag_terms={"on": True, "off": False}.get(lag_terms, lag_terms)).fit(train)
    rows = model.to_table()
    if as_json:
        click.echo(dumps("model", {"results": {
            "terms": rows, "state_names": model.state_names_, "A_hybrid": model.A_hybrid_.tolist(),
            "B_hybrid": model.B_hybrid_.tolist(), "selection": model.selection_,
            "target_source": model.target_source_}}))
        return
    cols = ["term", "channel", "nonlinearity", "static R2", "ARX R2", "memory gap", "dynamic", "analytic", "selected",
            "method", "paper_method", "entries changed", "fit error"]
    print_table([{c: _cell(r[c]) if r[c] is not None or c != "selected" else "none" for c in cols} for r in rows],
                cols)
    paper = [r for r in rows if r["paper_method"]]
    agree = sum(r["agrees"] for r in paper)
    click.echo()
    click.echo(f"The selector's method agrees with the paper's for {agree} of {len(paper)} terms.")
    for r in rows:
        if r["selected"] is None:
            click.echo(f"  {r['term']}: no rule of the selector fires (dynamic, nonlinearity "
                       f"{_cell(r['nonlinearity'])}); fitted with the fallback {r['method']}.")
    click.echo(f"dynamic: the held-out relative RMS error sqrt(1 - R2) of a static quadratic of the regressors "
               f"exceeds that of a first-order ARX of the same degree by more than {DYNAMIC_THRESHOLD:g} "
               f"(memory gap). analytic: a closed form of same-instant measured columns that explains "
               f"the term (R2 >= {ANALYTIC_MIN_R2:g}); derivatives do not count.")
    for r in rows:
        click.echo(f"  {r['term']}: {r['analytic because']}")
    for name, test in model.lag_test_.items():
        click.echo(f"  {name}: {'kept' if test['kept'] else 'left out'}: {test['reason']}")
    click.echo(f"Degrees over a {sweep} x {sweep} closed-loop sweep; fit error = relative RMS error of the term "
               f"model on the {runs} training runs (targets from the {model.target_source_}).")


def _cell(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4f}"
    return "" if value is None else str(value)
