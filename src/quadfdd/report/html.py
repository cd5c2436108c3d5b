"""A static HTML report: sections of text, tables and images, no scripts, no external files."""

from __future__ import annotations

import html
import re
from pathlib import Path

from quadfdd.core.output import write_text

STYLE = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em;max-width:100%}
td,th{border:1px solid #bbb;padding:3px 8px;overflow-wrap:anywhere}th{background:#eee}td.num{text-align:right;white-space:nowrap}
img{max-width:100%;box-sizing:border-box;border:1px solid #ddd;margin:0.5em 0}.note{color:#555}
details{margin:0.5em 0}details summary{cursor:pointer;color:#225}dl.legend-terms dt{font-weight:bold;display:inline}
dl.legend-terms dd{display:inline;margin:0 1em 0 0.3em}
.bad{color:#b00}.good{color:#070}
nav.toc{background:#f6f6f6;border:1px solid #ddd;padding:0.5em 1em;margin:1em 0}nav.toc ul{margin:0.2em 0}
.cards{display:flex;flex-wrap:wrap;gap:0.6em;margin:1em 0}
.card{border:1px solid #ccc;border-left:8px solid #999;border-radius:4px;padding:0.4em 0.8em;min-width:14em;
max-width:22em;font-size:0.88em;background:#fff;color:#222;text-decoration:none}
.card b.verdict{display:block;font-size:1.1em;margin-bottom:0.2em}.card dl{margin:0}
.card dt{display:inline;color:#666}.card dd{display:inline;margin:0 0 0 0.3em}.card dd:after{content:"";display:block}
.card.fault{border-left-color:#c62828}.card.fault b.verdict{color:#c62828}
.card.nofault{border-left-color:#2e7d32}.card.nofault b.verdict{color:#2e7d32}
.card.inconclusive{border-left-color:#ef8f00}.card.inconclusive b.verdict{color:#a85f00}
.legend span{display:inline-block;padding:0 0.5em;margin-right:0.5em;border-left:8px solid #999}
.legend .fault{border-color:#c62828}.legend .nofault{border-color:#2e7d32}.legend .inconclusive{border-color:#ef8f00}
figure{margin:0.8em 0}figcaption{font-size:0.85em;color:#444}"""

#: the CSS class of each verdict status (the card's colour)
STATUS_CLASS = {"fault": "fault", "no fault": "nofault", "inconclusive": "inconclusive"}



def table(rows: list[dict], columns=None, headers: dict | None = None) -> str:
    """An HTML table of dict rows; `headers` maps a column to the words its header shows."""
    if not rows:
        return "<p class='note'>(empty)</p>"
    columns = columns or list(dict.fromkeys(k for r in rows for k in r))
    headers = headers or {}
    head = "".join(f"<th>{html.escape(str(headers.get(c, c)))}</th>" for c in columns)
    body = "".join("<tr>" + "".join(_cell(r.get(c)) for c in columns) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _cell(v) -> str:
    number = isinstance(v, (int, float)) and not isinstance(v, bool)
    return f"<td{' class=num' if number else ''}>{html.escape(_fmt(v))}</td>"


def details(summary: str, inner: str) -> str:
    """A collapsible block: `summary` shown, `inner` (HTML) one click away."""
    return f"<details><summary>{html.escape(summary)}</summary>{inner}</details>"


def terms(items: dict) -> str:
    """A legend of abbreviations: term -> meaning."""
    return "<dl class='legend-terms note'>" + "".join(
        f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in items.items()) + "</dl>"


def percent(v, digits: int = 0) -> str:
    """A share as a percentage ('36 %'); '–' for none."""
    return "–" if v is None else f"{100 * v:.{digits}f} %"


def interval(v, ci) -> str:
    """A share with its 95 % interval, in percent: '0 % [0, 46]'."""
    if v is None:
        return "–"
    if not ci or ci[0] is None:
        return percent(v)
    return f"{percent(v)} [{100 * ci[0]:.0f}, {100 * ci[1]:.0f}]"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, (list, tuple)):
        return ", ".join(map(str, v))
    if isinstance(v, dict):
        return "; ".join(f"{k}: {_fmt(x)}" if isinstance(x, dict) else f"{k} {_fmt(x)}" for k, x in v.items())
    return "" if v is None else str(v)


def anchor(heading: str) -> str:
    """The id of a section: lower-case letters, digits and hyphens."""
    slug = re.sub(r"[^a-z0-9]+", "-", heading.lower()).strip("-")
    return slug or "section"


def write_report(path, title: str, sections: list[tuple[str, str]], summary: str = "") -> Path:
    """Write `sections` (heading, inner HTML) as one page: title, `summary` (e.g. verdict cards),
    a table of contents linking every section, then the sections."""
    path = Path(path)
    ids: list[str] = []
    for heading, _ in sections:
        base = key = anchor(heading)
        n = 2
        while key in ids:
            key, n = f"{base}-{n}", n + 1
        ids.append(key)
    toc = "".join(f"<li><a href='#{i}'>{html.escape(h)}</a></li>" for i, (h, _) in zip(ids, sections))
    parts = [(f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
              f"<style>{STYLE}</style></head><body><h1>{html.escape(title)}</h1>"), summary,
             f"<nav class='toc'><b>Contents</b><ul>{toc}</ul></nav>"]
    for key, (heading, inner) in zip(ids, sections):
        parts.append(f"<h2 id='{key}'>{html.escape(heading)}</h2>{inner}")
    parts.append("</body></html>")
    return write_text(path, "\n".join(parts))


def card(verdict: str, status: str, fields: dict, title: str = "", href: str = "") -> str:
    """One verdict card: a coloured edge by `status` ("fault", "no fault", "inconclusive"), the
    verdict in bold and `fields` (name -> value) below; a link to `href` (a section id) when given."""
    cls = STATUS_CLASS.get(status, "")
    rows = "".join(f"<dt>{html.escape(str(k))}</dt><dd>{html.escape(_fmt(v) or '-')}</dd>" for k, v in fields.items())
    head = f"<b>{html.escape(title)}</b><br>" if title else ""
    body = f"{head}<b class='verdict'>{html.escape(verdict)}</b><dl>{rows}</dl>"
    if href:
        return f"<a class='card {cls}' href='#{html.escape(href)}'>{body}</a>"
    return f"<div class='card {cls}'>{body}</div>"


def cards(items: list[str], legend: bool = True) -> str:
    """A row of cards, with the legend of their colours."""
    key = ("<p class='legend note'>Edge colour: <span class='fault'>fault</span><span class='nofault'>no fault"
           "</span><span class='inconclusive'>inconclusive</span> (the verdict at the model's false-alarm "
           "budget; compare with the label)</p>") if legend else ""
    return f"<div class='cards'>{''.join(items)}</div>{key}"


def figure(src: str, caption: str) -> str:
    """An image with its caption (also its alt text): every chart on a page has a title."""
    return f"<figure>{img(src, caption)}<figcaption>{html.escape(caption)}</figcaption></figure>"


def img(src: str, alt: str = "") -> str:
    return f"<img src='{html.escape(src)}' alt='{html.escape(alt)}'>"


def para(text: str, cls: str = "") -> str:
    return f"<p class='{cls}'>{html.escape(text)}</p>"
