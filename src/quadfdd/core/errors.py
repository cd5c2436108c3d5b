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
        packages = " ".join(f"'{r}'" for r in extra_requirements(extra)) or module
        raise MissingDependencyError(
            f"{module} is needed for this: install quadfdd[{extra}] (pip install -e '.[{extra}]' in the project's "
            f"folder) or its packages (pip install {packages})"
        ) from exc


def extra_requirements(extra: str) -> list[str]:
    """The requirements (``pyulog>=1.0``) of quadfdd's optional `extra`, as the installed package declares them
    (empty when its metadata is not installed): what to install without the project's folder at hand."""
    from importlib import metadata

    try:
        declared = metadata.requires("quadfdd") or []
    except metadata.PackageNotFoundError:
        return []
    out = []
    for line in declared:
        requirement, _, marker = line.partition(";")
        if marker.replace("'", '"').replace(" ", "") == f'extra=="{extra}"':
            out.append(requirement.strip())
    return out


class OutdatedModelError(QuadfddError):
    """A saved model an older quadfdd wrote, which this one cannot read the same way: refit it."""


class DamagedModelError(QuadfddError):
    """A saved model whose contents `fit` could not have written: `reason` says what, `remedy` what to do."""

    def __init__(self, reason: str, remedy: str):
        self.reason, self.remedy = reason, remedy
        super().__init__(f"the model file is damaged or incomplete ({reason}); {remedy}")


class UsageError(QuadfddError):
    """The command line itself is wrong (a bad option value or combination): exit status 2."""
