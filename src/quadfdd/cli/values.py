"""Click value types shared by the commands: values the library would refuse late are refused at parsing.

A bad value is a usage error (exit status 2, like every click usage error), named with its option.
"""

from __future__ import annotations

import math

import click

#: the vehicle parameter presets of `simulate` and `reproduce` (`quadfdd.vehicle.params.PARAM_PRESETS`)
PARAMS_CHOICES = ["table5", "paper", "quanser", "measured"]
PARAMS_HELP = ("Vehicle parameters: the paper's Table 5 (table5, = paper), Quanser's exact constants (quanser), or "
               "those identified on the measured Quanser rig (measured, see quadfdd rig).")


class FiniteFloat(click.ParamType):
    """A finite float (no nan, no inf), optionally bounded below: ``FiniteFloat(min=0, min_open=True)``."""

    name = "number"

    def __init__(self, min: float | None = None, min_open: bool = False):
        self.min, self.min_open = min, min_open

    def convert(self, value, param, ctx):
        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        if self.min is not None and (number < self.min or (self.min_open and number == self.min)):
            self.fail(f"{value!r} must be {'>' if self.min_open else '>='} {self.min:g}", param, ctx)
        return number


def non_empty(ctx, param, value):
    """Click callback refusing an empty string (or an empty item of a repeated option)."""
    values = value if isinstance(value, tuple) else (value,)
    if any(v is not None and not str(v).strip() for v in values):
        raise click.BadParameter("must not be empty", ctx=ctx, param=param)
    return value


def count(n: int, word: str, plural: str | None = None) -> str:
    """'1 run', '3 runs' (`plural` for irregular words)."""
    return f"{n} {word if n == 1 else plural or word + 's'}"
