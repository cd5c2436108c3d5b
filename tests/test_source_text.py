"""The source reads as the repository holds it: no outside document cited ("SPEC", "issue 12") in the
source, the benchmarks or the docs, every `docs/...md` § section the code cites exists, and no module longer
than one sitting's reading."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: a document outside the repository: the project's old spec, or an issue tracker's number
OUTSIDE = re.compile(r"\bSPEC\b|\bissue[- ]?#?\d+", re.IGNORECASE)
#: `docs/name.md` § Section name (up to the next closing parenthesis, comma or semicolon)
CITED = re.compile(r"`(docs/[\w.-]+\.md)`(?: § ([^);,]+))?")


#: the longest module, in lines
MAX_LINES = 500
#: modules over it, each being split by its owner (a new entry needs a reason; a module split leaves)
OVER = {
    "src/quadfdd/diagnosis/pipeline.py",
}


def sources(root: Path = ROOT):
    return sorted((root / "src").rglob("*.py"))


def texts(root: Path = ROOT):
    """What a reader of the repository reads: the source, the benchmarks, the README and the docs."""
    readme = [root / "README.md"] if (root / "README.md").is_file() else []
    return sources(root) + sorted((root / "benchmarks").glob("*.py")) + readme + sorted((root / "docs").glob("*.md"))


def outside_references(root: Path = ROOT) -> list[str]:
    return [f"{path.relative_to(root)}:{n}: {line.strip()}"
            for path in texts(root)
            for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1) if OUTSIDE.search(line)]


def broken_citations(root: Path = ROOT) -> list[str]:
    found = []
    for path in sources(root) + sorted((root / "benchmarks").glob("*.py")):
        text = " ".join(path.read_text(encoding="utf-8").split())  # a citation may wrap across lines
        for doc, section in CITED.findall(text):
            target = root / doc
            if not target.is_file():
                found.append(f"{path.relative_to(root)} cites {doc}, which does not exist")
                continue
            headings = {m.strip() for m in re.findall(r"^#+ (.+)$", target.read_text(encoding="utf-8"), re.M)}
            if section and section.strip() not in headings:
                found.append(f"{path.relative_to(root)} cites {doc} § {section.strip()}, not a heading there")
    return found


def test_no_reference_to_a_document_outside_the_repository():
    assert outside_references() == []


def test_every_cited_doc_section_exists():
    assert broken_citations() == []


def test_the_checks_see_an_outside_reference_and_a_missing_section(tmp_path):
    (tmp_path / "src").mkdir()
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs/notes.md").write_text("# Notes\n\n## Errata\n")
    (tmp_path / "src/a.py").write_text('"""As in SPEC §4 (issue 12); see `docs/notes.md` § Errata, `docs/notes.md`\n'
                                       '§ Missing part) and `docs/gone.md`."""\n')
    (tmp_path / "src/b.py").write_text('"""The SPE statistic, a specification, the issue of naming."""\n')
    (tmp_path / "benchmarks").mkdir()
    (tmp_path / "benchmarks/c.py").write_text('"""Goal (issue 16): 10 s."""\n')
    (tmp_path / "README.md").write_text("Measured again after issue-16.\n")
    assert outside_references(tmp_path) == ['src/a.py:1: """As in SPEC §4 (issue 12); see `docs/notes.md` § Errata, '
                                            '`docs/notes.md`', 'benchmarks/c.py:1: """Goal (issue 16): 10 s."""',
                                            "README.md:1: Measured again after issue-16."]
    assert broken_citations(tmp_path) == ["src/a.py cites docs/notes.md § Missing part, not a heading there",
                                          "src/a.py cites docs/gone.md, which does not exist"]


def test_no_module_is_longer_than_500_lines():
    long = {str(p.relative_to(ROOT)): n for p in sources()
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert set(long) - OVER == set(), long
