"""How a result shows itself in a notebook: a short ``repr``, an HTML card (``_repr_html_``) and ``to_frame``.

A result names the few fields that say what it found (`summary`); its repr lists them (never an array),
its HTML is a small table of them and, where the result holds rows or samples, the first rows of its
`to_frame()`. The dataclasses using it are declared with ``repr=False`` so that this repr is theirs.
"""

from __future__ import annotations

import html

#: rows of `to_frame()` an HTML card shows
HTML_ROWS = 12


class Display:
    """Mixin: ``repr`` and ``_repr_html_`` from `summary()`; the frame below it from `to_frame()` if any."""

    def summary(self) -> dict:
        """The few fields that say what this result found (short values only)."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(" + ", ".join(f"{k}={_short(v)!r}" for k, v in self.summary().items()) + ")"

    def _repr_html_(self) -> str:
        rows = "".join(f"<tr><th style='text-align:left'>{html.escape(str(k))}</th><td style='text-align:left'>"
                       f"{html.escape(str(_short(v)))}</td></tr>" for k, v in self.summary().items())
        out = f"<table><caption>{html.escape(type(self).__name__)}</caption>{rows}</table>"
        frame = self._html_frame()
        if frame is not None and len(frame):
            out += frame.head(HTML_ROWS).to_html(index=False, na_rep="")
            if len(frame) > HTML_ROWS:
                out += f"<p>… {len(frame)} rows in all: <code>.to_frame()</code></p>"
        return out

    def _html_frame(self):
        """The frame shown under the summary (None: none)."""
        return None


def _short(value, limit: int = 120):
    """A value as a repr shows it: floats to 4 significant digits, long texts and lists cut."""
    if isinstance(value, float):
        return float(f"{value:.4g}")
    if isinstance(value, (list, tuple)) and len(value) > 6:
        return f"[{len(value)} items]"
    if isinstance(value, str) and len(value) > limit:
        return value[: limit - 1] + "…"
    return value
