"""The data flow runs one way, checked module by module.

core < vehicle < plant < dataset (logs, mavlink, data) < model < monitoring < executors < fdd < runs, flight
< report < application < cli. Imports inside functions count as much as those at the top. Each import is
resolved to the module it reads (``from quadfdd.logs import read`` is quadfdd.logs.read), and on that graph
of modules: no module imports a later step; the readers (logs, mavlink, data) import nothing of the
simulator (plant), both stand on the vehicle, and the pipeline on runs nothing of the flight model; no two
modules import each other, directly or around a loop, inside a package too; no module imports a private
name (``_x``, or anything of a module ``_x``) of another package.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

#: step of each top-level name under quadfdd; a module may import its own step and the steps before it
STEPS = [
    {"quadfdd", "quadfdd.core"},
    {"quadfdd.vehicle"},
    {"quadfdd.plant"},
    {"quadfdd.logs", "quadfdd.mavlink", "quadfdd.data"},
    {"quadfdd.model"},
    {"quadfdd.monitoring"},
    {"quadfdd.parallel"},
    {"quadfdd.fdd"},
    {"quadfdd.runs", "quadfdd.flight"},
    {"quadfdd.report"},
    {"quadfdd.app", "quadfdd.rig"},
    {"quadfdd.cli", "quadfdd.__main__"},
]

#: (importer package, imported package) pairs that stay apart although the order of STEPS would allow them
APART = {
    # a log reader describes the vehicle without the simulator
    ("quadfdd.logs", "quadfdd.plant"), ("quadfdd.mavlink", "quadfdd.plant"), ("quadfdd.data", "quadfdd.plant"),
    # the paper's pipeline on runs knows nothing of flights (the flight model builds on it, not the reverse)
    ("quadfdd.runs", "quadfdd.flight"),
}

#: (importer, imported) module pairs that go against the flow on purpose
ALLOWED = {
    # A result object offers .plot() returning the figure (python-control's convention, STYLE.md):
    # the chart code lives in report, which imports diagnosis for the stage names, so each plot()
    # imports its chart function lazily; diagnosis loads without matplotlib and calls nothing else of report.
    ("quadfdd.fdd.result", "quadfdd.report.charts"),
    ("quadfdd.runs.montecarlo", "quadfdd.report.charts"),
    ("quadfdd.flight.log_score", "quadfdd.report.flight_charts"),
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
    """Every quadfdd module `path` imports (``from quadfdd.core import schema`` names quadfdd.core.schema)."""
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


def package_of(name: str) -> str:
    """quadfdd.logs.timeline.segments -> quadfdd.logs; a top-level module is its own package."""
    return ".".join(name.split(".")[:2])


def module_graph(src: Path = SRC) -> dict[str, set[str]]:
    """Every quadfdd module and the quadfdd modules it imports."""
    return {module_name(path, src): imports_of(path, src) for path in sorted((src / "quadfdd").rglob("*.py"))}


def violations(src: Path = SRC) -> list[str]:
    found = []
    for me, imported in module_graph(src).items():
        for other in sorted(imported):
            if step_of(other) > step_of(me) and (me, other) not in ALLOWED:
                found.append(f"{me} imports {other}")
            elif (package_of(me), package_of(other)) in APART:
                found.append(f"{me} imports {other} ({package_of(me)} stays apart from {package_of(other)})")
    return found


def cycles(src: Path = SRC) -> list[list[str]]:
    """The loops of the module graph (its strongly connected components of more than one module)."""
    graph = module_graph(src)
    order, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):  # Tarjan's algorithm
        order[v] = low[v] = len(order)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v] & graph.keys():
            if w not in order:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], order[w])
        if low[v] == order[v]:
            component = []
            while not component or component[-1] != v:
                component.append(stack.pop())
                on_stack.discard(component[-1])
            if len(component) > 1 or v in graph[v]:
                found.append(sorted(component))

    for v in graph:
        if v not in order:
            visit(v)
    return sorted(found)


def is_private(part: str) -> bool:
    return part.startswith("_") and not part.startswith("__")


def private_imports(src: Path = SRC) -> list[str]:
    """Imports of another package's private module or name (a module's own package may use them)."""
    found = []
    for path in sorted((src / "quadfdd").rglob("*.py")):
        me = module_name(path, src)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [(a.name, None) for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                targets = [(node.module, a.name) for a in node.names]
            else:
                continue
            for module, name in targets:
                if module.split(".")[0] != "quadfdd" or package_of(module) == package_of(me):
                    continue
                if any(map(is_private, module.split("."))) or (name is not None and is_private(name)):
                    found.append(f"{me} imports {module}{'' if name is None else '.' + name}")
    return found


def test_no_module_imports_a_later_step():
    assert violations() == []


def test_no_modules_import_each_other():
    assert cycles() == []


def test_no_private_name_of_another_package_is_imported():
    assert private_imports() == []


#: the packages that read data: none imports the simulator
READERS = ("quadfdd.logs", "quadfdd.mavlink", "quadfdd.data")


def test_readers_import_nothing_of_plant():
    """Stated on its own, as the order of STEPS alone would allow it."""
    graph = module_graph()
    assert [m for m, imported in graph.items() if package_of(m) == "quadfdd.logs"]  # the walk sees logs
    assert {(m, o) for m, imported in graph.items() for o in imported
            if package_of(m) in READERS and package_of(o) == "quadfdd.plant"} == set()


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


def test_the_checks_see_a_loop_a_private_name_and_a_reader_using_the_simulator(tmp_path):
    for folder in ("quadfdd", "quadfdd/logs", "quadfdd/plant", "quadfdd/model"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "__init__.py").write_text("")
    (tmp_path / "quadfdd/logs/a.py").write_text("from quadfdd.logs.b import f\n")
    (tmp_path / "quadfdd/logs/b.py").write_text("def f():\n    from quadfdd.logs import a\n")
    (tmp_path / "quadfdd/logs/reader.py").write_text("import quadfdd.plant.sim\n")
    (tmp_path / "quadfdd/plant/sim.py").write_text("from quadfdd.plant._fast import loop\n")
    (tmp_path / "quadfdd/plant/_fast.py").write_text("")
    (tmp_path / "quadfdd/model/m.py").write_text("from quadfdd.plant.sim import _loop\nimport quadfdd.plant._fast\n")
    assert cycles(tmp_path) == [["quadfdd.logs.a", "quadfdd.logs.b"]]
    assert private_imports(tmp_path) == ["quadfdd.model.m imports quadfdd.plant.sim._loop",
                                         "quadfdd.model.m imports quadfdd.plant._fast"]
    assert violations(tmp_path) == ["quadfdd.logs.reader imports quadfdd.plant.sim "
                                    "(quadfdd.logs stays apart from quadfdd.plant)"]


def test_the_architecture_names_only_modules_that_exist():
    """Every ``name.py`` docs/architecture.md names is a module of the package, a test or a benchmark."""
    import re

    root = SRC.parent
    text = (root / "docs" / "architecture.md").read_text(encoding="utf-8")
    known = {p.name for folder in ("src", "tests", "benchmarks") for p in (root / folder).rglob("*.py")}
    known |= {str(p.relative_to(root / folder)) for folder in ("src/quadfdd", ".") for p in (root / folder).rglob("*.py")}
    assert sorted({n for n in re.findall(r"`([\w/]+\.py)`", text) if n not in known and n.split("/")[-1] not in known}) == []


#: the most modules a folder holds (its __init__ aside): a folder says its job
MAX_MODULES = 15


def test_no_folder_holds_more_than_15_modules():
    folders = {p.parent for p in (SRC / "quadfdd").rglob("*.py")}
    sizes = {str(f.relative_to(SRC)): len([p for p in f.glob("*.py") if p.name != "__init__.py"]) for f in folders}
    assert {f: n for f, n in sizes.items() if n > MAX_MODULES} == {}


def test_no_two_modules_share_a_name_outside_the_command_line():
    """A module's name says its job: two ``flight.py`` or ``tep.py`` in different folders do not (the
    command line's modules are named after their commands, and ``__init__``/``__main__`` are Python's)."""
    names: dict[str, list[str]] = {}
    for p in (SRC / "quadfdd").rglob("*.py"):
        if p.stem not in ("__init__", "__main__") and "cli" not in p.relative_to(SRC).parts:
            names.setdefault(p.stem, []).append(str(p.relative_to(SRC)))
    assert {n: paths for n, paths in names.items() if len(paths) > 1} == {}
