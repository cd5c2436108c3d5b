"""Errors a user can cause; the CLI prints their message alone, without a traceback."""


class QuadfddError(Exception):
    """An error caused by input: the message says what was wrong and what to do."""


class NotFittedError(QuadfddError, AttributeError):
    """An estimator was used before `fit`."""


class DataError(QuadfddError, ValueError):
    """Data that cannot be used as given (shape, type, NaN): also a ValueError, as numpy and
    scikit-learn callers expect of bad input."""


class DataTypeError(DataError, TypeError):
    """Data of a type that is not numbers (e.g. a dict in an array): also a TypeError."""


class MissingDependencyError(QuadfddError, ImportError):
    """An optional dependency is not installed."""


def require(module: str, extra: str):
    """Import `module` or raise a `MissingDependencyError` naming the extra that provides it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(
            f"{module} is needed for this; install it with: pip install 'quadfdd[{extra}]'"
        ) from exc


class OutdatedModelError(QuadfddError):
    """A saved model an older quadfdd wrote, which this one cannot read the same way: refit it."""


class DamagedModelError(QuadfddError):
    """A saved model whose contents `fit` could not have written: `reason` says what, `remedy` what to do."""

    def __init__(self, reason: str, remedy: str):
        self.reason, self.remedy = reason, remedy
        super().__init__(f"the model file is damaged or incomplete ({reason}); {remedy}")


class UsageError(QuadfddError):
    """The command line itself is wrong (a bad option value or combination): exit status 2."""
