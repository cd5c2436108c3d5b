"""The estimator contract's parameter access, for every fitted object of the package (scikit-learn style)."""

from __future__ import annotations

import inspect

from quadfdd.errors import QuadfddError


class ParamsMixin:
    """`get_params` / `set_params` from the constructor's keyword arguments (stored under their names)."""

    @classmethod
    def _param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [n for n, p in sig.parameters.items() if n != "self" and p.kind is p.POSITIONAL_OR_KEYWORD]

    def get_params(self, deep: bool = True) -> dict:
        """Constructor parameters as a dict."""
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params):
        """Set constructor parameters; they take effect at the next `fit`. Returns self."""
        known = self._param_names()
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise QuadfddError(f"unknown {type(self).__name__} parameter(s) {unknown}; known: {known}")
        for name, value in params.items():
            setattr(self, name, value)
        return self
