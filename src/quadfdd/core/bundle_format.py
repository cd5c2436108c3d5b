"""What marks a file as a quadfdd bundle: the format name and version at the head of its ``meta.json``.

Below both `quadfdd.core.persist` (which writes and reads bundles) and `quadfdd.core.output` (which lets a
model path be replaced only by a model), so that neither imports the other.
"""

from __future__ import annotations

import zipfile

FORMAT = "quadfdd-bundle"
#: the newest container layout this version writes and reads
FORMAT_VERSION = 1


def is_quadfdd_bundle(path) -> bool:
    """Whether `path` is a zip holding a quadfdd bundle's ``meta.json`` (read bounded, never fully)."""
    try:
        with zipfile.ZipFile(path) as zf:
            info = zf.getinfo("meta.json")
            if info.file_size > 1 << 20:
                return False
            with zf.open(info) as member:
                head = member.read(1 << 20)
    except (OSError, KeyError, zipfile.BadZipFile, NotImplementedError, RuntimeError, ValueError, EOFError):
        return False
    return f'"format": "{FORMAT}"'.encode() in head or f'"format":"{FORMAT}"'.encode() in head
