"""The data flow runs one way: no module of an earlier step imports a module of a later one.

vehicle < plant < dataset (io) < model < monitoring < executors < diagnosis < report < application < cli. The
modules every step speaks (errors, the column contract in `schema`, the estimator mixin, JSON and
progress helpers) come first. Imports inside functions count as much as those at the top.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

#: step of each top-level name under quadfdd; a module may import its own step and the steps before it
STEPS = [
    {"quadfdd", "quadfdd.errors", "quadfdd.schema", "quadfdd.estimator", "quadfdd.jsonutil", "quadfdd.progress",
     "quadfdd.threads"},
    {"quadfdd.vehicle"},
    {"quadfdd.plant"},
    {"quadfdd.io"},
    {"quadfdd.model"},
    {"quadfdd.monitoring"},
    {"quadfdd.parallel"},
    {"quadfdd.diagnosis"},
    {"quadfdd.report"},
    {"quadfdd.app", "quadfdd.rig"},
    {"quadfdd.cli", "quadfdd.__main__"},
]

#: (importer, imported) pairs that go against the flow on purpose
ALLOWED = {
    # A result object offers .plot() returning the figure (python-control's convention, STYLE.md):
    # the chart code lives in report, which imports diagnosis for the stage names, so each plot()
    # imports its chart function lazily; diagnosis loads without matplotlib and calls nothing else of report.
    ("quadfdd.diagnosis.result", "quadfdd.report.charts"),
    ("quadfdd.diagnosis.montecarlo", "quadfdd.report.charts"),
    ("quadfdd.diagnosis.flight", "quadfdd.report.flight"),
}


def module_name(path: Path, src: Path = SRC) -> str:
    parts = list(path.relative_to(src).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def is_module(name: str, src: Path = SRC) -> bool:
    base = src.joinpath(*name.split("."))
    return base.with_suffix(".py").exists() or (base / "__init__.py").exists()


def imports_of(path: Path, src: Path = SRC) -> set[str]:
    """Every quadfdd module `path` imports (``from quadfdd import schema`` names quadfdd.schema)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] == "quadfdd")
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                and node.module.split(".")[0] == "quadfdd":
            subs = {f"{node.module}.{a.name}" for a in node.names if is_module(f"{node.module}.{a.name}", src)}
            out.update(subs or {node.module})
    return out


def step_of(name: str) -> int:
    parts = name.split(".")
    for key in (".".join(parts[:2]), name, parts[0]):
        for k, step in enumerate(STEPS):
            if key in step:
                return k
    raise AssertionError(f"{name} is in no step of the data flow: add it to STEPS in {__file__}")


def violations(src: Path = SRC) -> list[str]:
    found = []
    for path in sorted((src / "quadfdd").rglob("*.py")):
        me = module_name(path, src)
        for other in sorted(imports_of(path, src)):
            if step_of(other) > step_of(me) and (me, other) not in ALLOWED:
                found.append(f"{me} imports {other}")
    return found


def test_no_module_imports_a_later_step():
    assert violations() == []


def test_allowed_exceptions_are_still_needed():
    """An exception nobody needs any more leaves the list, so that it stays short and true."""
    used = {(module_name(p), o) for p in (SRC / "quadfdd").rglob("*.py") for o in imports_of(p)}
    assert ALLOWED <= used


def test_the_check_sees_a_violation(tmp_path):
    """The walk finds a lazy import of a later step inside a function (so a green test means something)."""
    for folder in ("quadfdd", "quadfdd/plant", "quadfdd/report"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "__init__.py").write_text("")
    (tmp_path / "quadfdd/report/charts.py").write_text("")
    (tmp_path / "quadfdd/plant/bad.py").write_text("def f():\n    from quadfdd.report import charts\n")
    assert violations(tmp_path) == ["quadfdd.plant.bad imports quadfdd.report.charts"]
