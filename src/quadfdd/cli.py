"""The `quadfdd` command line. Each sub-command lives beside the code it drives and is added here."""

from __future__ import annotations

import sys

import click

from quadfdd import __version__
from quadfdd.errors import QuadfddError


class _Group(click.Group):
    """A click group that turns a QuadfddError into one clear message and exit code 2."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except QuadfddError as exc:
            click.echo(f"Error: {exc}", err=True)
            sys.exit(2)


@click.group(cls=_Group)
@click.version_option(__version__, prog_name="quadfdd")
def main():
    """Fault detection and diagnosis for quadrotors: simulate, model, monitor, diagnose."""


# Sub-commands register after the group; each module imports only click at import time, so that
# `quadfdd --help` stays fast.
from quadfdd.diagnosis.cli import (diagnose_command, evaluate_command, fit_command,  # noqa: E402
                                   reproduce_command)
from quadfdd.diagnosis.flight_cli import fleet_command, live_command, log_command  # noqa: E402
from quadfdd.io.logs_cli import logs_info  # noqa: E402
from quadfdd.model.cli import model_command  # noqa: E402
from quadfdd.monitoring.cli import tep as _tep  # noqa: E402
from quadfdd.plant.cli import simulate_command  # noqa: E402
from quadfdd.rig.cli import rig_command  # noqa: E402

for _command in (reproduce_command, simulate_command, fit_command, diagnose_command, evaluate_command, _tep,
                 logs_info, log_command, fleet_command, live_command, model_command, rig_command):
    main.add_command(_command)
