"""`quadfdd simulate`: write a dataset of simulated healthy and faulty runs."""

from __future__ import annotations

import click

from quadfdd.cli.defaults import Default
from quadfdd.cli.values import PARAMS_CHOICES, PARAMS_HELP, FiniteFloat, count, non_empty
from quadfdd.core import progress as show

MAKE_DATASET = "quadfdd.plant.experiment:make_dataset"
#: refuse a dataset whose frame would need more than this (rows × columns × 8 bytes, twice while built)
MAX_DATASET_BYTES = 4 << 30


@click.command("simulate")
@click.option("--healthy-runs", default=Default(MAKE_DATASET, "healthy_runs"), show_default=True,
              type=click.IntRange(min=0), help="Healthy runs.")
@click.option("--fault", "faults", multiple=True, default=Default(MAKE_DATASET, "faults"), show_default=True,
              callback=non_empty,
              help="Fault group(s): A, B, rotor:I, motor:I, stuck:I, sensor:psi|theta|phi, healthy. Repeatable.")
@click.option("--runs", default=Default(MAKE_DATASET, "runs"), show_default=True, type=click.IntRange(min=0),
              help="Runs per fault group.")
@click.option("--samples", default=1541, show_default=True, type=click.IntRange(min=1),
              help="Samples per run at the log rate (1541 at 500 Hz = 3.08 s: the paper's 155 samples once fit "
                   "decimates to 50 Hz).")
@click.option("--log-rate", default=500.0, show_default=True, type=FiniteFloat(min=0, min_open=True),
              help="Logging rate (Hz); the default is the control rate, so the rotor-speed residual is not aliased "
                   "(fit decimates to 50 Hz after computing it).")
@click.option("--severity", default=None, type=FiniteFloat(), help="Fault severity (default: the preset's).")
@click.option("--onset", default=Default(MAKE_DATASET, "onset"), show_default=True, type=FiniteFloat(min=0),
              help="Fault onset (s).")
@click.option("--params", "preset", default="table5", show_default=True, type=click.Choice(PARAMS_CHOICES),
              help=PARAMS_HELP)
@click.option("--rates", default=Default("quadfdd.vehicle.sensors:SensorConfig", "rates"), show_default=True,
              type=click.Choice(["filter", "true"]),
              help="Measured Euler-angle rates (and the body rates r, q, p from them) from the derivative filter "
                   "or the true state.")
@click.option("--seed", default=Default(MAKE_DATASET, "seed"), show_default=True, type=click.IntRange(min=0),
              help="Random seed.")
@click.option("--out", "out", default="data.csv", show_default=True, type=click.Path(dir_okay=False),
              help="Output file, .csv or .parquet (needs quadfdd[parquet]).")
@click.option("--force", is_flag=True, help="Replace an existing --out file.")
@show.verbosity_options
def simulate_command(healthy_runs, faults, runs, samples, log_rate, severity, onset, preset, rates, seed, out, force):
    """Simulate the hover stand and write one row per sample."""
    from quadfdd.core.errors import UsageError, require
    from quadfdd.core.output import check_output
    from quadfdd.data.dataset import data_suffix, write_frame
    from quadfdd.plant.experiment import make_dataset
    from quadfdd.vehicle.params import PARAM_PRESETS
    from quadfdd.vehicle.sensors import SensorConfig

    if data_suffix(check_output(out, kind="dataset", force=force), output=True) == ".parquet":  # fail on a bad path, suffix or
        require("pyarrow", "parquet")                                  # a missing writer before simulating
    from quadfdd.core.errors import QuadfddError
    from quadfdd.plant.faults import fault_preset

    for name in faults:
        try:
            fault_preset(name, severity=severity, onset=onset)
        except QuadfddError as exc:
            raise UsageError(f"--fault {name}: {exc}") from None
    rows = (healthy_runs + len(faults) * runs) * samples
    estimate = rows * 40 * 8 * 2
    if estimate > MAX_DATASET_BYTES:
        raise UsageError(f"{rows} rows would need about {estimate / 2**30:.0f} GiB of memory (limit "
                         f"{MAX_DATASET_BYTES / 2**30:.0f} GiB); ask for fewer runs or --samples, or simulate in parts")
    show.step(f"simulating {healthy_runs + len(faults) * runs} runs")
    frame = make_dataset(healthy_runs, faults, runs, samples, seed, severity=severity, onset=onset,
                         params=PARAM_PRESETS[preset](), log_rate=log_rate, sensors=SensorConfig(rates=rates))
    write_frame(frame, out)
    n_runs = frame["run"].nunique()
    click.echo(f"wrote {len(frame)} rows ({count(n_runs, 'run')} x {count(samples, 'sample')}, "
               f"{len(frame.columns)} columns) to {out}")
