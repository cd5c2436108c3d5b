"""The page checker in a real browser: headless Chromium lays a page out and every element wider than the
1,100 px column, every image that does not load or is drawn too small, and text below 9 px is found.
Skips where no Chromium is installed (`apt-get install chromium`)."""

from __future__ import annotations

import pytest

from quadfdd.report import html
from quadfdd.report.check import check_page, chromium, render_problems

needs_browser = pytest.mark.skipif(chromium() is None, reason="no headless Chromium on PATH")


def _png(path, width: int, height: int = 40) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(width / 100, height / 100), dpi=100)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def test_without_a_browser_the_render_check_says_so(tmp_path, monkeypatch):
    from quadfdd.report import check

    monkeypatch.setattr(check, "chromium", lambda: None)
    page = html.write_report(tmp_path / "index.html", "t", [("a", html.para("x"))])
    assert check.render_problems(page) is None


@needs_browser
def test_a_page_that_fits_has_no_problems(tmp_path):
    _png(tmp_path / "small.png", 600)
    rows = [{"method": "paper", "detection": "100 %", "false alarms [95 %]": "0 % [0, 46]"}] * 3
    page = html.write_report(tmp_path / "index.html", "fits", [
        ("Table", html.table(rows)), ("Chart", html.figure("small.png", "a chart that fits")),
        ("Fold", html.details("more", html.table(rows)))])
    assert check_page(page) == []
    assert render_problems(page) == []


@needs_browser
def test_wide_tables_missing_images_shrunk_charts_and_tiny_text_are_found(tmp_path):
    _png(tmp_path / "wide.png", 2000)
    # numbers do not wrap: 30 columns of them cannot fit 800 px (words and headers wrap, so they can)
    wide = [{f"column_number_{i}": 0.45925812643990044 for i in range(30)}]
    folded = [{f"another_long_header_{i}": 123456789 for i in range(30)}]
    page = html.write_report(tmp_path / "index.html", "broken", [
        ("Wide", html.table(wide)), ("Missing", html.img("absent.png", "gone")),
        ("Shrunk", html.figure("wide.png", "a chart drawn at half its size")),
        ("Tiny", "<p style='font-size:7px'>small print</p>"),
        ("Folded", html.details("open me", html.table(folded)))])
    problems = render_problems(page)
    text = "\n".join(problems)
    assert sum("px past the 800 px column" in p and p.startswith("<table>") for p in problems) == 2, text
    assert any('"gone" does not load' in p for p in problems), text  # named by its alt text
    assert any("drawn at 40 % of its size (2000 px wide)" in p for p in problems), text
    assert any('"small print" has 7.0 px text' in p for p in problems), text
