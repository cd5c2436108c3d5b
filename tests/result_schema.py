"""Every JSON document quadfdd writes is checked here against the schema the package publishes."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema

from quadfdd.core.jsonutil import result_schema

VALIDATOR = jsonschema.Draft202012Validator(result_schema())


def valid(doc):
    """`doc` (a dict, a JSON text or a path to a JSON file) after checking it against the result schema; the
    error names the field that breaks it."""
    if isinstance(doc, Path):
        doc = doc.read_text(encoding="utf-8")
    if isinstance(doc, str):
        doc = json.loads(doc)
    problems = sorted(VALIDATOR.iter_errors(doc), key=lambda e: list(e.absolute_path))
    assert not problems, "\n".join(f"{'/'.join(map(str, e.absolute_path)) or '(top)'}: {e.message[:300]}"
                                   for e in problems[:5])
    return doc
