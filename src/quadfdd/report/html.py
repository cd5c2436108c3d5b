"""A static HTML report: sections of text, tables and images, no scripts, no external files."""

from __future__ import annotations

import html
from pathlib import Path

from quadfdd.io.output import write_text

STYLE = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}td,th{border:1px solid #bbb;padding:3px 8px}
th{background:#eee}img{max-width:100%;border:1px solid #ddd;margin:0.5em 0}.note{color:#555}
.bad{color:#b00}.good{color:#070}"""


def table(rows: list[dict], columns=None) -> str:
    """An HTML table of dict rows."""
    if not rows:
        return "<p class='note'>(empty)</p>"
    columns = columns or list(dict.fromkeys(k for r in rows for k in r))
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(r.get(c)))}</td>" for c in columns) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, (list, tuple)):
        return ", ".join(map(str, v))
    if isinstance(v, dict):
        return "; ".join(f"{k}: {_fmt(x)}" if isinstance(x, dict) else f"{k} {_fmt(x)}" for k, x in v.items())
    return "" if v is None else str(v)


def write_report(path, title: str, sections: list[tuple[str, str]]) -> Path:
    """Write `sections` (heading, inner HTML) as one page."""
    path = Path(path)
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
             f"<style>{STYLE}</style></head><body><h1>{html.escape(title)}</h1>"]
    for heading, inner in sections:
        parts.append(f"<h2>{html.escape(heading)}</h2>{inner}")
    parts.append("</body></html>")
    return write_text(path, "\n".join(parts))


def img(src: str, alt: str = "") -> str:
    return f"<img src='{html.escape(src)}' alt='{html.escape(alt)}'>"


def para(text: str, cls: str = "") -> str:
    return f"<p class='{cls}'>{html.escape(text)}</p>"
