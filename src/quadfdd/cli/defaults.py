"""Option defaults taken from the library: an option that sets an estimator's (or a function's) parameter
has that parameter's default, read from its signature when click needs it, so that it is typed once.

The lookup imports the library only then (the command runs, or its own ``--help`` shows the default),
so that ``quadfdd --help`` stays as fast as the commands' modules, which import only click.
"""

from __future__ import annotations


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
        value = self()  # shown as click shows a default given as a value
        return ", ".join(map(str, value)) if isinstance(value, (list, tuple)) else str(value)

    def __repr__(self) -> str:
        return f"Default({self.target!r}, {self.name!r})"
