"""`quadfdd simulate`: write a dataset of simulated healthy and faulty runs."""

from __future__ import annotations

import click


@click.command("simulate")
@click.option("--healthy-runs", default=15, show_default=True, type=click.IntRange(min=0), help="Healthy runs.")
@click.option("--fault", "faults", multiple=True, default=("A",), show_default=True,
              help="Fault group(s): A, B, rotor:I, motor:I, stuck:I, sensor:psi|theta|phi, healthy. Repeatable.")
@click.option("--runs", default=12, show_default=True, type=click.IntRange(min=0), help="Runs per fault group.")
@click.option("--samples", default=1541, show_default=True, type=click.IntRange(min=1),
              help="Samples per run at the log rate (1541 at 500 Hz = 3.08 s: the paper's 155 samples once fit "
                   "decimates to 50 Hz).")
@click.option("--log-rate", default=500.0, show_default=True, type=float,
              help="Logging rate (Hz); the default is the control rate, so the rotor-speed residual is not aliased "
                   "(fit decimates to 50 Hz after computing it).")
@click.option("--severity", default=None, type=float, help="Fault severity (default: the preset's).")
@click.option("--onset", default=0.0, show_default=True, type=float, help="Fault onset (s).")
@click.option("--params", "preset", default="paper", show_default=True, type=click.Choice(["paper", "table5", "quanser", "measured"]),
              help="Parameter preset: paper Table 5 (= table5), Quanser's exact constants, or those identified "
                   "on the measured Quanser rig (quadfdd rig).")
@click.option("--rates", default="filter", show_default=True, type=click.Choice(["filter", "true"]),
              help="Measured rates from the derivative filter or the true state.")
@click.option("--seed", default=0, show_default=True, type=int, help="Random seed.")
@click.option("--out", "out", default="data.parquet", show_default=True, type=click.Path(dir_okay=False),
              help="Output file, .parquet (needs quadfdd[parquet]) or .csv.")
def simulate_command(healthy_runs, faults, runs, samples, log_rate, severity, onset, preset, rates, seed, out):
    """Simulate the hover stand and write one row per sample."""
    from quadfdd.io.dataset import _suffix, write_frame
    from quadfdd.plant.experiment import make_dataset
    from quadfdd.plant.params import PARAM_PRESETS
    from quadfdd.plant.sensors import SensorConfig
    from pathlib import Path

    _suffix(Path(out))  # fail on a bad suffix before simulating
    if not Path(out).parent.exists():
        from quadfdd.errors import QuadfddError
        raise QuadfddError(f"the folder {Path(out).parent} does not exist; create it or choose another --out")
    frame = make_dataset(healthy_runs, faults, runs, samples, seed, severity=severity, onset=onset,
                         params=PARAM_PRESETS[preset](), log_rate=log_rate, sensors=SensorConfig(rates=rates))
    write_frame(frame, out)
    n_runs = frame["run"].nunique()
    click.echo(f"wrote {len(frame)} rows ({n_runs} runs x {samples} samples, {len(frame.columns)} columns) to {out}")
