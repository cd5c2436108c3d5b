"""`quadfdd rig`: identify and validate the models on the measured Quanser hover rig."""

from __future__ import annotations

import json
from pathlib import Path

import click

from quadfdd.cli.defaults import Default
from quadfdd.core import progress as show


@click.command("rig")
@click.argument("data_dir", type=click.Path(file_okay=False))
@click.option("--report", "report_dir", default=None, type=click.Path(file_okay=False),
              help="Write charts, index.html and rig.json here.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON instead of tables.")
@click.option("--seed", default=Default("quadfdd.rig.study:run_study", "seed"), show_default=True,
              type=click.IntRange(min=0),
              help="Seed of the simulated runs.")
@show.verbosity_options
def rig_command(data_dir, report_dir, as_json, seed):
    """Identify the prior model's gains on the measured rig in DATA_DIR and validate every model."""
    import sys

    from quadfdd.core.jsonutil import dumps, envelope
    from quadfdd.logs.quanser import read_quanser_hover
    from quadfdd.rig.noise import quantisation, rate_spectra
    from quadfdd.rig.study import markdown, run_study, summarize

    if report_dir is not None:
        from quadfdd.core.output import check_report_folder

        check_report_folder(report_dir, inputs=[data_dir])
    frame = read_quanser_hover(data_dir)
    study = run_study(frame, seed=seed, progress=show.step)
    quant = quantisation(frame)
    spectra = rate_spectra(frame, study["params"]["measured"], seed=seed)
    summary = summarize(study, {"quantisation": quant, "rate_rms": {
        "measured": spectra["rms_measured"].tolist(), "simulated": spectra["rms_simulated"].tolist()}})
    if as_json:
        click.echo(dumps("rig", {"results": summary}))
    else:
        for line in markdown(summary).split("\n"):
            click.echo(line)
        for note in summary["notes"]:
            click.echo(f"note: {note}", err=True)
    if report_dir:
        from quadfdd.core.output import staged_report, write_text
        from quadfdd.report.rig_charts import write_rig_report

        with staged_report(Path(report_dir)) as folder:  # the page and rig.json put in place together
            path = write_rig_report(folder, frame, study, summary, spectra, quant)
            write_text(folder / "rig.json", json.dumps(envelope("rig", {"results": summary}), indent=1))
        click.echo(f"report: {Path(report_dir) / path.name}", err=True)
    sys.stdout.flush()
