"""The one table printer of the command line: left-aligned columns, two spaces apart."""

from __future__ import annotations

import click


def cell(value) -> str:
    """A value as the tables print it: floats to 2 decimals (also inside an interval or a list: '[0.00, 0.60]'),
    counts as 'yaw 2', None as an empty cell."""
    if isinstance(value, float):
        return f"{value:.2f}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(cell(v) for v in value) + "]"
    if isinstance(value, dict):
        return ", ".join(f"{k} {cell(v)}" for k, v in value.items())
    return "" if value is None else str(value)


def print_table(rows, columns=None, fmt=cell) -> None:
    """Echo `rows` (dicts) as a table, one column per key (`columns`, default every key in first-seen order).

    `fmt` turns a value into its cell; rows of ready-made strings print as they are.
    """
    if not rows:
        return
    cols = list(columns) if columns is not None else list(dict.fromkeys(k for r in rows for k in r))
    widths = {c: max(len(c), *(len(fmt(r.get(c))) for r in rows)) for c in cols}
    click.echo("  ".join(c.ljust(widths[c]) for c in cols))
    for r in rows:
        click.echo("  ".join(fmt(r.get(c)).ljust(widths[c]) for c in cols))
