"""The one table printer of the command line: left-aligned columns, two spaces apart, within 100 columns."""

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


#: the width the terminal tables fit (``--wide``: no limit, every column)
WIDTH = 100


def print_table(rows, columns=None, fmt=cell, headers=None, width: int | None = WIDTH) -> None:
    """Echo `rows` (dicts) as a table, one column per key (`columns`, default every key in first-seen order).

    `fmt` turns a value into its cell; rows of ready-made strings print as they are. `headers` maps a key to
    the header printed over it (default: the key). With `width` the table fits that many characters: first
    headers wider than their cells break onto a second line at a space, then the widest columns are
    narrowed, their longer cells cut with '…' (a command chooses its columns so that this is the
    exception), the first column last (it names the row: two logs cut to one prefix would read alike);
    None prints every cell whole (``--wide``).
    """
    if not rows:
        return
    cols = list(columns) if columns is not None else list(dict.fromkeys(k for r in rows for k in r))
    heads = {c: str((headers or {}).get(c, c)) for c in cols}
    texts = [{c: fmt(r.get(c)) for c in cols} for r in rows]
    widths = {c: max(len(heads[c]), *(len(t[c]) for t in texts)) for c in cols}
    header_lines = [heads]
    room = None if width is None else width - 2 * (len(cols) - 1)
    if room is not None and sum(widths.values()) > room:
        split = {c: _two_lines(heads[c], max(len(t[c]) for t in texts)) for c in cols}
        if any(len(lines) == 2 for lines in split.values()):
            header_lines = [{c: lines[k] if k < len(lines) else "" for c, lines in split.items()} for k in (0, 1)]
            widths = {c: max(*(len(part) for part in split[c]), *(len(t[c]) for t in texts)) for c in cols}
        _narrow(widths, room)
    for line in [*header_lines, *texts]:
        click.echo("  ".join(_cut(line[c], widths[c]).ljust(widths[c]) for c in cols).rstrip())


def _two_lines(head: str, cells: int) -> list[str]:
    """`head` as one line, or as two broken at the space that leaves the narrower column when it is wider
    than its `cells`."""
    if len(head) <= cells or " " not in head:
        return [head]
    cuts = [i for i, ch in enumerate(head) if ch == " "]
    best = min(cuts, key=lambda i: max(cells, i, len(head) - i - 1))
    return [head[:best], head[best + 1:]]


def _narrow(widths: dict, room: int, least: int = 6) -> None:
    """Narrow the widest columns, one character at a time, until they fit `room` (none below `least`); the
    first column only once the others are at `least`."""
    first, *others = widths
    while sum(widths.values()) > room:
        widest = max(others, key=widths.get, default=first)
        if widths[widest] <= least:
            widest = first
            if widths[first] <= least:
                return
        widths[widest] -= 1


def _cut(text: str, n: int) -> str:
    return text if len(text) <= n else text[: n - 1] + "…"


def wide_option(command):
    """``--wide``: every column of the command's tables, each cell whole (default: the columns that fit 100)."""
    return click.option("--wide", is_flag=True,
                        help="Print every column, each cell whole (default: the main columns, within 100 characters; "
                             "--json has everything).")(command)


def table_width(wide: bool) -> int | None:
    return None if wide else WIDTH
