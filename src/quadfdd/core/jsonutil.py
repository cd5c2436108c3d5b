"""JSON for results: numpy scalars and arrays become Python values, non-finite floats become null,
dataclasses (a verdict, its episodes) become objects of their fields.

numpy is not imported here: a numpy value exists only once numpy is loaded, so the checks look for it
in `sys.modules` (the command line's start, which imports this module, then loads no numpy)."""

from __future__ import annotations

import dataclasses
import math
import sys

from quadfdd.core.terminal import unicode_text


class _NoNumpy:
    """Stands for numpy before it is loaded: no value is an instance of its types."""

    ndarray = generic = number = ()


def _np():
    return sys.modules.get("numpy") or _NoNumpy


def jsonable(obj):
    """A copy of `obj` that `json.dumps` accepts with ``allow_nan=False``, its strings valid Unicode (a lone
    surrogate, an undecodable byte of a file name, written as ``\\xNN``: `quadfdd.core.terminal.unicode_text`)."""
    np = _np()
    if isinstance(obj, str):
        return unicode_text(obj)
    if isinstance(obj, dict):
        return {unicode_text(str(k)): jsonable(v) for k, v in obj.items()}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def json_default(value):
    """`default=` hook of `json.dumps` for numpy scalars and arrays."""
    np = _np()
    if isinstance(value, (np.generic, np.ndarray)):
        return jsonable(value)
    raise TypeError(f"{type(value).__name__} is not JSON-serialisable")


def all_finite(obj) -> bool:
    """Whether every number in a nest of dicts and lists (e.g. a loaded meta.json) is finite."""
    if isinstance(obj, dict):
        return all(all_finite(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return all(all_finite(v) for v in obj)
    if isinstance(obj, int):  # bool too; a Python int is finite however large
        return True
    if isinstance(obj, (float, _np().number)):
        return math.isfinite(obj)
    return True


#: where the JSON Schema every document of `envelope` follows is published (package data)
SCHEMA = "schemas/result.schema.json"


def envelope(command: str, payload, key: str | None = None, errors=None) -> dict:
    """The one shape of every command's JSON document (``--json`` and the report folders' files).

    An object (never a bare list) with ``quadfdd_version``, ``command``, the results under one key and
    ``errors``, a list of ``{"source", "path", "reason"}`` (`error_entry`; empty when every input was
    used). A dict payload's keys sit beside the head (its results under ``results``); a list payload
    goes under `key` (``runs``, ``logs``). Values pass through `jsonable` (numpy values become Python
    values, NaN and infinities become null). `result_schema` is the published JSON Schema of it.
    """
    from quadfdd import __version__

    head = {"quadfdd_version": __version__, "command": command}
    if isinstance(payload, dict):
        body = {k: v for k, v in payload.items() if k not in head}
    elif key is None:
        raise ValueError("a list payload needs a key")
    else:
        body = {key: payload}
    if errors is not None:
        body["errors"] = list(errors)
    body.setdefault("errors", [])
    return jsonable({**head, **body})


def error_entry(path, reason: str) -> dict:
    """One entry of a document's ``errors``: the input's file name, its path as given, one line on why."""
    from pathlib import PurePath

    return {"source": PurePath(str(path)).name, "path": str(path), "reason": str(reason)}


def result_schema() -> dict:
    """The JSON Schema (draft 2020-12) of every document `envelope` makes, as published in the package."""
    import json
    from importlib import resources

    return json.loads(resources.files("quadfdd").joinpath(SCHEMA).read_text(encoding="utf-8"))


def dumps(command: str, payload, key: str | None = None, errors=None) -> str:
    """`envelope` as one line of strict JSON (no NaN): one document per command, ready for ``jq``."""
    import json

    return json.dumps(envelope(command, payload, key, errors), allow_nan=False)
