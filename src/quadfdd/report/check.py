"""Check a written report page the way a reader's browser would meet it, with the standard library only.

`check_page` parses the HTML (`html.parser`), and lists what a reader would trip on: a tag left open
or closed out of order, an image whose file is missing, a chart (image) without alt text or caption,
a link to a section (``#id``) that no element carries, a page without a title or contents.
"""

from __future__ import annotations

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
