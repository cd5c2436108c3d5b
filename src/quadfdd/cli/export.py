"""`quadfdd export`: a flight log written as a dataset (CSV or Parquet) to work on it elsewhere."""

from __future__ import annotations

import click

from quadfdd.cli.defaults import Default
from quadfdd.cli.logs import log_selection, read_options_decorator, segment_options, segment_thresholds


@click.command("export")
@click.argument("log", type=click.Path(dir_okay=False))
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False),
              help="The dataset to write: .csv or .parquet (the suffix chooses).")
@click.option("--run", "run", default=Default("quadfdd.data.export:export_log", "run"), show_default=True,
              type=click.IntRange(min=0),
              help="The run number the log's rows get (to append several logs into one dataset later).")
@click.option("--airborne", is_flag=True,
              help="Keep only the log's best armed, airborne segment (the segment options below), with a "
                   "'steady' column; default: every row.")
@click.option("--force", is_flag=True, help="Replace an existing --out file.")
@read_options_decorator
@segment_options
def export_command(log, out, run, airborne, force, rate_hz, airframe, battery_voltage, min_throttle, max_tilt_deg, max_rate,
                   min_duration, skip_start, **kw):
    """Write a flight log (.ulg, .bin, .tlog) in the dataset schema (run, t, angles, rates, V1..Vn, ...)."""
    from quadfdd.core.output import check_output
    from quadfdd.data.dataset import data_suffix
    from quadfdd.data.export import export_log
    from quadfdd.flight.model import read_options

    data_suffix(check_output(out, inputs=[log], kind="dataset", force=force), output=True)  # before reading the log
    segment = segment_thresholds(min_throttle, max_tilt_deg, max_rate, min_duration, skip_start) if airborne else None
    _, what = export_log(log, out, run=run, segment=segment,
                         read={**read_options(rate_hz, airframe, battery_voltage), **log_selection(kw)})
    click.echo(f"wrote {what}")
