"""The charts of one run as jobs: each is (kind, diagnosis, path), a function of one run's diagnosis
that writes one file. They are drawn by this process, one after the other (a forked helper process
drawing half of them did not shorten `reproduce` measurably: see the README's benchmarks)."""

from __future__ import annotations

from quadfdd.report import charts

#: the chart of each job kind: a function of one diagnosis returning a figure
KINDS = {"statistics": "stage_charts", "coarse": "coarse_contribution_chart", "fine": "fine_contribution_chart"}


def draw(job) -> str:
    """Draw one job (kind, diagnosis, path) into its file; returns the path."""
    kind, diag, path = job
    return charts.save(getattr(charts, KINDS[kind])(diag), path)
