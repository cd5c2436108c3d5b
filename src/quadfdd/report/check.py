"""Check a written report page the way a reader's browser would meet it.

`check_page` parses the HTML (`html.parser`, the standard library only), and lists what a reader
would trip on: a tag left open or closed out of order, an image whose file is missing, a chart
(image) without alt text or caption, a link to a section (``#id``) that no element carries, a page
without a title or contents. `render_problems` lays the page out in headless Chromium, where one is
installed, and lists what does not fit an 800 px window or is too small to read.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
import tempfile
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

#: elements that never have a closing tag
VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "track", "wbr"}


class _Page(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.problems: list[str] = []
        self.ids: list[str] = []
        self.links: list[str] = []
        self.images: list[dict] = []
        self.title = ""
        self._text: list[str] | None = None
        self._figure: dict | None = None
        self.has_toc = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if a.get("id"):
            self.ids.append(a["id"])
        if tag == "a" and a.get("href"):
            self.links.append(a["href"])
        if tag == "nav" and "toc" in (a.get("class") or "").split():
            self.has_toc = True
        if tag == "img":
            image = {"src": a.get("src", ""), "alt": (a.get("alt") or "").strip(), "caption": "",
                     "in_figure": self._figure is not None}
            self.images.append(image)
            if self._figure is not None:
                self._figure["images"].append(image)
        if tag == "figure":
            self._figure = {"images": []}
        if tag in ("title", "figcaption"):
            self._text = []
        if tag not in VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)
        if tag not in VOID:
            self.stack.pop()

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.problems.append(f"</{tag}> closes {'<' + self.stack[-1] + '>' if self.stack else 'nothing'} "
                                 f"(line {self.getpos()[0]})")
            if tag in self.stack:
                while self.stack and self.stack.pop() != tag:
                    pass
            return
        self.stack.pop()
        if tag == "title" and self._text is not None:
            self.title, self._text = "".join(self._text).strip(), None
        elif tag == "figcaption" and self._text is not None:
            caption, self._text = "".join(self._text).strip(), None
            if self._figure is not None:
                for image in self._figure["images"]:
                    image["caption"] = caption
        elif tag == "figure":
            self._figure = None

    def handle_data(self, data):
        if self._text is not None:
            self._text.append(data)


def check_page(path) -> list[str]:
    """Problems a reader would meet on the report page at `path` (an empty list: none).

    Checked: the HTML parses with every tag closed in order; the page has a title and a table of
    contents; every image it references exists beside it (relative paths only: a report is one
    folder) and has alt text and a caption; every ``#id`` link names an element of the page.
    """
    path = Path(path)
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    page.close()
    problems = list(page.problems)
    problems += [f"<{t}> is never closed" for t in page.stack]
    if not page.title:
        problems.append("the page has no <title>")
    if not page.has_toc:
        problems.append("the page has no table of contents (<nav class='toc'>)")
    duplicates = sorted({i for i in page.ids if page.ids.count(i) > 1})
    problems += [f"id {i!r} is used more than once" for i in duplicates]
    ids = set(page.ids)
    for href in page.links:
        if href.startswith("#") and unquote(href[1:]) not in ids:
            problems.append(f"link {href} points to no section of the page")
    for image in page.images:
        src = image["src"]
        parsed = urlparse(src)
        if not src:
            problems.append("an image has no src")
        elif parsed.scheme or src.startswith("/") or ".." in Path(parsed.path).parts:
            problems.append(f"image {src} is not a file inside the report folder")
        elif not (path.parent / unquote(parsed.path)).is_file():
            problems.append(f"image {src} does not exist")
        if not image["alt"]:
            problems.append(f"image {src} has no alt text")
        if not image["caption"]:
            problems.append(f"image {src} has no caption (<figure> with <figcaption>)")
    return problems


#: the page column every report is laid out for (the body's max-width in `quadfdd.report.html.STYLE`)
COLUMN_PX = 1100
#: the smallest text a reader is asked to read, on the page and inside a chart
MIN_TEXT_PX = 9.0
#: the smallest text drawn in a chart (8 pt at the charts' 90 dpi), so a chart shown at less than this
#: share of its size has text below `MIN_TEXT_PX`
CHART_TEXT_PX = 10.0
#: the browser window: a narrow laptop window or a tablet, narrower than the 1,100 px column, so the page
#: must fit 800 px (its tables wrap, its charts are at most 800 px wide)
WINDOW = (800, 1000)

#: measures the laid-out page in the browser and writes what it found into the DOM, as JSON
_MEASURE = """<script>
window.addEventListener('load', function () {
  // what a reader can unfold must fit too
  var folds = document.querySelectorAll('details');
  for (var d = 0; d < folds.length; d++) folds[d].open = true;
  var out = [], body = document.body, column = body.getBoundingClientRect();
  var right = column.right + 1;
  function name(el) {
    var text = (el.innerText || el.getAttribute('alt') || el.getAttribute('src') || '').trim().slice(0, 60);
    return '<' + el.tagName.toLowerCase() + (el.id ? ' id=' + el.id : '') + '> "' + text.replace(/\\s+/g, ' ') + '"';
  }
  var all = body.querySelectorAll('*');
  for (var i = 0; i < all.length; i++) {
    var el = all[i];
    if (el.id === 'quadfdd-check') continue;
    var r = el.getBoundingClientRect();
    if (r.width === 0 && r.height === 0) continue;
    var parent = el.parentElement;
    if (r.right > right && !(parent && parent.getBoundingClientRect().right > right)) {
      out.push(name(el) + ' is ' + Math.round(r.width) + ' px wide and ends ' + Math.round(r.right - column.right) +
               ' px past the ' + Math.round(column.width) + ' px column');
    }
    if (el.tagName === 'IMG') {
      if (!el.complete || el.naturalWidth === 0) { out.push(name(el) + ' does not load'); continue; }
      var scale = r.width / el.naturalWidth;
      if (scale * CHART_TEXT < MIN_TEXT) {
        out.push(name(el) + ' is drawn at ' + Math.round(100 * scale) + ' % of its size (' + el.naturalWidth +
                 ' px wide): its text shrinks below ' + MIN_TEXT + ' px');
      }
    }
    var own = false;
    for (var k = 0; k < el.childNodes.length; k++) {
      var c = el.childNodes[k];
      if (c.nodeType === 3 && c.textContent.trim()) { own = true; break; }
    }
    if (own) {
      var size = parseFloat(getComputedStyle(el).fontSize);
      if (size < MIN_TEXT) out.push(name(el) + ' has ' + size.toFixed(1) + ' px text');
    }
  }
  var pre = document.createElement('pre');
  pre.id = 'quadfdd-check';
  pre.textContent = JSON.stringify(out);
  body.appendChild(pre);
});
</script>"""


def chromium() -> str | None:
    """The headless Chromium (or Chrome) on PATH, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


def render_problems(path, browser: str | None = None, timeout: float = 120.0) -> list[str] | None:
    """What a reader's browser shows wrong on the report page at `path`; None without a browser.

    The page is laid out by headless Chromium in an 800 px wide window, every ``<details>`` fold
    opened, and measured there: any element that runs past the page's column (800 px there), an image
    that does not load or is drawn so small that a chart's text falls below 9 px, and text set
    below 9 px. The measuring script runs
    in a copy of the page beside it (so the images resolve) that is removed afterwards.
    """
    browser = browser or chromium()
    if browser is None:
        return None
    path = Path(path).resolve()
    script = (_MEASURE.replace("CHART_TEXT", repr(CHART_TEXT_PX)).replace("MIN_TEXT", repr(MIN_TEXT_PX)))
    page = path.read_text(encoding="utf-8")
    page = page.replace("</body>", script + "</body>") if "</body>" in page else page + script
    fd, copy = tempfile.mkstemp(prefix=".check-", suffix=".html", dir=path.parent)
    profile = tempfile.mkdtemp(prefix="quadfdd-chromium-")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(page)
        cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--allow-file-access-from-files",
               f"--user-data-dir={profile}", f"--window-size={WINDOW[0]},{WINDOW[1]}", "--virtual-time-budget=10000",
               "--dump-dom", Path(copy).as_uri()]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    finally:
        os.unlink(copy)
        shutil.rmtree(profile, ignore_errors=True)
    found = re.search(r"<pre id=\"quadfdd-check\">(.*?)</pre>", done.stdout, re.S)
    if not found:
        return [f"the browser did not lay the page out (exit {done.returncode}: "
                f"{(done.stderr.strip().splitlines() or ['no message'])[-1][:200]})"]
    return json.loads(html.unescape(found.group(1)))
