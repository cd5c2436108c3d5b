"""The estimator contract of every fitted object of the package (scikit-learn style).

`ParamsMixin` gives `get_params` / `set_params` from the constructor's keyword arguments, and checks
them against the constraints a class declares once, in `_parameter_constraints` (as scikit-learn's
estimators do): {parameter: [allowed, ...]}, each allowed form one of

- `Interval(low, high, closed=..., whole=False)`: a finite real (or whole) number in a range;
- `Options(a, b, ...)`: one of these values;
- `Instance(cls)`: an instance of `cls`; a part that is itself a `ParamsMixin` is checked in turn;
- `None`: the value None;
- `bool`: True or False.

`_validate_params()` refuses the first parameter outside its constraints with one sentence that names
the class, the parameter, what is allowed and what was given. `fit` calls it, and so does a model's
loading, so that a saved file cannot hold what the constructor would refuse.

`check_is_fitted` is the one fitted check: an estimator names the attribute its `fit` sets
(`_fitted_attribute`) and what a user does first (`_fit_hint`); before that, every method that needs
the fitted state raises `NotFittedError` with that sentence.
"""

from __future__ import annotations

import inspect
import math
import numbers

from quadfdd.core.errors import NotFittedError, QuadfddError

#: the longest window (s) any part takes: no run or flight lasts a day, and a window of 1e300 s (a model file
#: edited by hand) would ask for an array of that many samples
LONGEST_WINDOW_S = 86400.0


class Interval:
    """A finite real number (`whole`: a whole number, not a bool) between `low` and `high` (None: unbounded)."""

    def __init__(self, low=None, high=None, closed="both", whole=False):
        self.low, self.high, self.closed, self.whole = low, high, closed, whole

    def accepts(self, value) -> bool:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral if self.whole else numbers.Real):
            return False
        if not math.isfinite(float(value)):
            return False
        left = self.closed in ("both", "left")
        right = self.closed in ("both", "right")
        if self.low is not None and not (value >= self.low if left else value > self.low):
            return False
        return self.high is None or (value <= self.high if right else value < self.high)

    def __str__(self) -> str:
        kind = "a whole number" if self.whole else "a finite number"
        parts = []
        if self.low is not None:
            parts.append(f"{'>=' if self.closed in ('both', 'left') else '>'} {self.low:g}")
        if self.high is not None:
            parts.append(f"{'<=' if self.closed in ('both', 'right') else '<'} {self.high:g}")
        return kind + (" " + " and ".join(parts) if parts else "")


class Options:
    """One of the given values."""

    def __init__(self, *values):
        self.values = values

    def accepts(self, value) -> bool:
        return any(value == v and type(value) is type(v) for v in self.values)

    def __str__(self) -> str:
        return "one of " + ", ".join(repr(v) for v in self.values)


class Instance:
    """An instance of `cls` (its own parameters checked when it declares constraints)."""

    def __init__(self, cls):
        self.cls = cls

    def accepts(self, value) -> bool:
        return isinstance(value, self.cls)

    def __str__(self) -> str:
        return f"a {self.cls.__name__}"


def _accepts(allowed, value) -> bool:
    if allowed is None:
        return value is None
    if allowed is bool:
        return isinstance(value, bool)
    return allowed.accepts(value)


def _describe(allowed) -> str:
    return "None" if allowed is None else "True or False" if allowed is bool else str(allowed)


def check_is_fitted(estimator, attribute: str | None = None) -> None:
    """Refuse an unfitted `estimator`: `NotFittedError` "<Class> is not fitted: <its _fit_hint>" unless it
    holds `attribute` (default: its `_fitted_attribute`, what its `fit` sets)."""
    if not hasattr(estimator, attribute or estimator._fitted_attribute):
        raise NotFittedError(f"{type(estimator).__name__} is not fitted: "
                             f"{getattr(estimator, '_fit_hint', 'call fit first')}")


class ParamsMixin:
    """`get_params` / `set_params` from the constructor's keyword arguments (stored under their names),
    checked by `_validate_params` against the class's declared `_parameter_constraints`; the fitted check
    (`check_is_fitted`) from `_fitted_attribute` and `_fit_hint`."""

    #: {parameter: [allowed forms]} (see the module); a parameter not listed is not checked here
    _parameter_constraints: dict = {}
    #: the attribute `fit` sets (its presence marks a fitted object)
    _fitted_attribute: str = ""
    #: what a user does before using the fitted state
    _fit_hint: str = "call fit first"

    def _check_fitted(self) -> None:
        check_is_fitted(self)

    @classmethod
    def _param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [n for n, p in sig.parameters.items() if n != "self" and p.kind is p.POSITIONAL_OR_KEYWORD]

    def __repr__(self) -> str:
        """``Class(name=value, ...)`` of the constructor parameters, as scikit-learn shows an estimator."""
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params(deep=False).items())
        return f"{type(self).__name__}({args})"

    def get_params(self, deep: bool = True) -> dict:
        """Constructor parameters as a dict; with `deep`, a part's own as ``part__name`` as well."""
        out = {name: getattr(self, name) for name in self._param_names()}
        if deep:
            for name, value in list(out.items()):
                if isinstance(value, ParamsMixin):
                    out.update({f"{name}__{k}": v for k, v in value.get_params(deep=True).items()})
        return out

    def set_params(self, **params):
        """Set constructor parameters (``part__name`` sets a part's); they take effect at the next `fit`.
        Returns self."""
        known = self._param_names()
        nested: dict = {}
        for name, value in params.items():
            head, sep, rest = name.partition("__")
            if sep and head in known and isinstance(getattr(self, head), ParamsMixin):
                nested.setdefault(head, {})[rest] = value
            elif name not in known:
                raise QuadfddError(f"unknown {type(self).__name__} parameter {name!r}; known: {known}")
        for name, value in params.items():
            if "__" not in name:
                setattr(self, name, value)
        for head, sub in nested.items():
            getattr(self, head).set_params(**sub)
        return self

    def _validate_params(self) -> None:
        """Refuse, with one sentence, the first parameter outside `_parameter_constraints`."""
        for name, allowed in self._parameter_constraints.items():
            value = getattr(self, name)
            if not any(_accepts(a, value) for a in allowed):
                raise QuadfddError(f"{type(self).__name__}: {name} must be "
                                   f"{' or '.join(_describe(a) for a in allowed)}; got {value!r}")
            if isinstance(value, ParamsMixin):
                value._validate_params()
