"""Option defaults taken from the library: an option that sets an estimator's (or a function's) parameter
has that parameter's default, read from its signature when click needs it, so that it is typed once.

The value a command runs with is looked up by importing the library when the command runs. A
command's ``--help`` only shows it: that reads the default from the library's source text instead
(`source_default`: a literal, or a module constant that is one), so that no help imports numpy; a
default the source does not spell as a literal falls back to the import.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

#: what `source_default` returns when the source does not give the default as a literal
UNKNOWN = object()


class Default:
    """The default of parameter `name` of `target` (``"module:Class"``, ``"module:function"`` or
    ``"module:Class.method"``), as click's ``default=``: called for the value, shown by ``str``.

    Parameters
    ----------
    target : str
    name : str
        A parameter of `target`, or ``part__name`` of an estimator's default part.
    cli : callable, optional
        The option's value for the library's default (e.g. None -> 0 for "0 turns it off").
    """

    def __init__(self, target: str, name: str, cli=None):
        self.target, self.name, self.cli = target, name, cli

    def library(self):
        """The parameter's default in the library."""
        import importlib
        import inspect

        module, _, qualname = self.target.partition(":")
        obj = importlib.import_module(module)
        for part in qualname.split("."):
            obj = getattr(obj, part)
        if "__" in self.name:  # a part's parameter (``part__name``): the default part's, as built by the class
            return obj().get_params(deep=True)[self.name]
        param = inspect.signature(obj).parameters[self.name]
        if param.default is inspect.Parameter.empty:
            raise TypeError(f"{self.target} parameter {self.name!r} has no default")
        return param.default

    def __call__(self):
        value = self.library()
        return self.cli(value) if self.cli is not None else value

    def __str__(self) -> str:
        # shown as click shows a default given as a value; read from the source, so that --help imports nothing
        value = source_default(self.target, self.name)
        value = self() if value is UNKNOWN else (self.cli(value) if self.cli is not None else value)
        return ", ".join(map(str, value)) if isinstance(value, (list, tuple)) else str(value)

    def __repr__(self) -> str:
        return f"Default({self.target!r}, {self.name!r})"


def source_default(target: str, name: str):
    """The default of parameter `name` of `target` (as `Default`) read from the quadfdd source without
    importing it: a literal, or a name the module (or the module it is imported from) assigns a
    literal; `UNKNOWN` otherwise (a computed default, a class whose ``__init__`` is inherited)."""
    module, _, qualname = target.partition(":")
    tree = _tree(module)
    if tree is None:
        return UNKNOWN
    if "__" in name:
        return _part_default(tree, module, qualname, *name.split("__", 1))
    node = tree
    for part in qualname.split("."):
        node = next((n for n in node.body if isinstance(n, (ast.ClassDef, ast.FunctionDef)) and n.name == part), None)
        if node is None:
            return UNKNOWN
    if isinstance(node, ast.ClassDef):
        init = next((n for n in node.body if isinstance(n, ast.FunctionDef) and n.name == "__init__"), None)
        if init is None:  # a dataclass: the field's value in the class body
            field = next((n for n in node.body if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name)
                          and n.target.id == name), None)
            return UNKNOWN if field is None or field.value is None else _literal(field.value, module)
        node = init
    args = node.args
    positional = args.posonlyargs + args.args
    for arg, default in zip(positional[len(positional) - len(args.defaults):], args.defaults):
        if arg.arg == name:
            return _literal(default, module)
    for arg, default in zip(args.kwonlyargs, args.kw_defaults):
        if arg.arg == name and default is not None:
            return _literal(default, module)
    return UNKNOWN


def _part_default(tree, module: str, qualname: str, part: str, name: str):
    """The default of parameter `name` of the part `part` that class `qualname`'s ``__init__`` builds
    (``self.part = Part(name=...) if part is None else part``): the keyword given there, else the part
    class's own default."""
    cls = next((n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == qualname), None)
    init = None if cls is None else next(
        (n for n in cls.body if isinstance(n, ast.FunctionDef) and n.name == "__init__"), None)
    for stmt in ast.walk(init) if init is not None else ():
        if not (isinstance(stmt, ast.Assign) and any(isinstance(t, ast.Attribute) and t.attr == part
                                                     for t in stmt.targets)):
            continue
        call = stmt.value.body if isinstance(stmt.value, ast.IfExp) else stmt.value
        if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Name)):
            return UNKNOWN
        given = next((k.value for k in call.keywords if k.arg == name), None)
        if given is not None:
            return _literal(given, module)
        source = next((s.module for s in tree.body if isinstance(s, ast.ImportFrom) and s.module and s.level == 0
                       and any((a.asname or a.name) == call.func.id for a in s.names)), module)
        return source_default(f"{source}:{call.func.id}", name)
    return UNKNOWN


def _literal(node, module: str, depth: int = 0):
    """The value of expression `node` of `module` when it is a literal or a name bound to one."""
    try:
        return ast.literal_eval(node)
    except ValueError:
        pass
    if not isinstance(node, ast.Name) or depth > 3:
        return UNKNOWN
    tree = _tree(module)
    for stmt in tree.body:
        if isinstance(stmt, ast.Assign) and any(isinstance(t, ast.Name) and t.id == node.id for t in stmt.targets):
            return _literal(stmt.value, module, depth + 1)
        if isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name) and stmt.target.id == node.id:
            return UNKNOWN if stmt.value is None else _literal(stmt.value, module, depth + 1)
        if isinstance(stmt, ast.ImportFrom) and stmt.module and stmt.level == 0:
            for alias in stmt.names:
                if (alias.asname or alias.name) == node.id:
                    return _literal(ast.Name(id=alias.name), stmt.module, depth + 1)
    return UNKNOWN


@functools.cache
def _tree(module: str):
    """The parsed source of a quadfdd module (None for another package's, or one not found)."""
    if module != "quadfdd" and not module.startswith("quadfdd."):
        return None
    root = Path(__file__).resolve().parents[1]
    base = root.joinpath(*module.split(".")[1:])
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return ast.parse(path.read_text(encoding="utf-8"))
    return None
