"""Save and load fitted models as a *bundle*: a zip holding ``meta.json`` and ``arrays.npz``.

A bundle is plain data: JSON for parameters and names, ``.npz`` for arrays, read without pickle
(each array's header checked before it is read) so that loading a file never runs code from it.

Every saved model part has ``to_bundle() -> (meta, arrays)`` and ``cls.from_bundle(meta, arrays)``,
which checks every value as `fit` would have left it. A part made of parts stores each under a
prefix with `nest` and reads it back with `unnest` (a ``"/"`` in a prefix is a path: the meta of
``"monitors/detection"`` is at ``meta["monitors"]["detection"]``, its arrays are named
``"monitors/detection/<name>"``). A top-level model takes ``save(path)`` and ``load(path)`` from
`Saved`, which write and read the file with `save_bundle` and `load_bundle`. (``to_dict()`` is not
persistence: it is the JSON-ready dict of a result, a `Diagnosis` or a `LogScore`.)

Layout of ``meta.json``::

    {"format": "quadfdd-bundle", "format_version": 1, "kind": "<kind>", "kind_version": <layout>,
     "quadfdd_version": "<version that wrote it>", ...the model's meta...}

``kind_version`` is the layout of that kind's meta and arrays (`KIND_VERSIONS`): a file of an older
layout is refused with what to do (refit), one of a newer layout with "upgrade quadfdd".
"""

from __future__ import annotations

import io
import json
import os
import stat
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from quadfdd import __version__
from quadfdd.core.bundle_format import FORMAT, FORMAT_VERSION
from quadfdd.core.errors import QuadfddError, UsageError
from quadfdd.core.jsonutil import json_default
from quadfdd.core.output import _what, atomic_write

RESERVED_KEYS = ("format", "format_version", "kind", "kind_version", "quadfdd_version")
#: the layout version of each kind's meta and arrays this quadfdd writes (files without one are layout 1),
#: and what a user does with a file of an older layout. Layout 2: every part nested by `nest`; layout 3
#: (the pipeline and the flight model that holds one): the pipeline's options by part, its decimation;
#: layout 4: the detection monitor keeps its α-limits (the calibrated scale is the rules', not the monitor's);
#: layout 5 (the flight model): its options by part, as the pipeline's.
KIND_VERSIONS = {
    "double-granularity-fdd": (4, "refit it with 'quadfdd fit'"),
    "flight-fdd": (5, "refit it with 'quadfdd log --train HEALTHY --save MODEL'"),
    "hybrid-model": (2, "fit it again (HybridModel().fit(healthy).save(path))"),
    "pca-monitor": (1, "fit it again (PCAMonitor().fit(healthy).save(path))"),
}
#: what each kind of saved model is and the commands that use it, for the message when one is handed
#: to the other's command (the two pipelines monitor different variables: neither can score the other's data)
KIND_USES = {
    "double-granularity-fdd": ("dataset model fitted by 'quadfdd fit' on simulated or exported runs",
                               ("'quadfdd diagnose MODEL DATA' (DATA: a .csv/.parquet dataset; a flight log "
                                "becomes one with 'quadfdd export LOG --out data.csv')")),
    "flight-fdd": ("flight-log model saved by 'quadfdd log --train HEALTHY --save'",
                   "'quadfdd log --model', 'quadfdd fleet --model' or 'quadfdd live --model'"),
}
#: what a model file is, for the message when the file given is missing or is none
WHAT_A_MODEL_IS = "a model is the .zip that 'quadfdd fit' or 'quadfdd log --train HEALTHY --save' wrote"

_META_NAME = "meta.json"
_ARRAYS_NAME = "arrays.npz"
#: bounds on what loading may decompress, checked from the zip directories before reading: the
#: largest model of the project is well under 1 MB, so these only stop decompression bombs
MAX_META_BYTES = 8 << 20
MAX_ARRAYS_BYTES = 256 << 20
_COMPRESSIONS = (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED)
#: the kinds of array a model holds (numpy's dtype.kind): real floats, integers, booleans, text
ARRAY_KINDS = frozenset("fiubU")


def save_bundle(path, kind: str, meta: Mapping, arrays: Mapping[str, np.ndarray]) -> Path:
    """Write a bundle of `kind` holding `meta` (JSON) and `arrays` (npz) to `path`.

    Parameters
    ----------
    path : str or path-like
        File to write; its folder must exist. Written to a temporary file first and moved in
        place, so a crash never leaves half a bundle under the final name.
    kind : str
        What the bundle holds (e.g. ``"pca-monitor"``); `load_bundle` checks it.
    meta : mapping
        JSON-serialisable metadata (numpy scalars and arrays are converted). Must not use the
        reserved keys ``format``, ``format_version``, ``kind``, ``kind_version``, ``quadfdd_version``.
    arrays : mapping of str to array-like
        Arrays to store. Keys may contain ``"/"`` to nest. Strings are stored as fixed-width
        unicode arrays; object arrays are refused because they would need pickle to load.

    Returns
    -------
    Path
        The path written.
    """
    path = Path(path)
    if not isinstance(kind, str) or not kind:
        raise QuadfddError("a bundle needs a non-empty string `kind`")
    clash = [k for k in RESERVED_KEYS if k in meta]
    if clash:
        raise QuadfddError(f"bundle meta may not use the reserved keys {clash}; rename them")
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "kind": kind,
              "kind_version": KIND_VERSIONS.get(kind, (1,))[0], "quadfdd_version": __version__}
    try:
        text = json.dumps({**header, **meta}, default=json_default, allow_nan=False, indent=1)
    except (TypeError, ValueError) as exc:
        raise QuadfddError(f"bundle meta is not JSON-serialisable: {exc}") from exc
    buffer = io.BytesIO()
    np.savez(buffer, **{key: _storable(key, value) for key, value in arrays.items()})

    if not path.parent.is_dir():
        raise QuadfddError(f"cannot write {path}: folder {path.parent} does not exist")
    with atomic_write(path) as tmp, zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(_META_NAME, text)
        zf.writestr(_ARRAYS_NAME, buffer.getvalue())
    return path


def load_bundle(path, kind: str) -> tuple[dict, dict[str, np.ndarray]]:
    """Read a bundle written by `save_bundle` and check that it holds `kind`.

    Parameters
    ----------
    path : str or path-like
        The bundle file.
    kind : str
        The kind expected; a bundle of another kind is refused.

    Returns
    -------
    meta : dict
        The whole ``meta.json``: the reserved keys (``format``, ``format_version``, ``kind``,
        ``kind_version``, ``quadfdd_version``) and the caller's metadata.
    arrays : dict of str to ndarray
        The stored arrays, loaded without pickle.

    Raises
    ------
    QuadfddError
        When the file is missing, is not a zip or is corrupt, is not a quadfdd bundle, holds
        another kind, was written in a newer or unknown format version, or holds its kind in a
        layout this version does not read (`KIND_VERSIONS`).
    """
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise UsageError(f"{path} does not exist; {WHAT_A_MODEL_IS}") from None
    except OSError as exc:
        raise UsageError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if not stat.S_ISREG(mode):  # never opened: a FIFO would wait for a writer, a device never end
        raise UsageError(f"{path} is {_what(mode)}, not a model file; give the .zip a quadfdd command saved")
    if not zipfile.is_zipfile(path):
        raise QuadfddError(f"{path} is not a quadfdd model (not a zip file); {WHAT_A_MODEL_IS}")
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            missing = {_META_NAME, _ARRAYS_NAME} - names
            if missing:
                raise QuadfddError(
                    f"{path} is not a quadfdd bundle (it lacks {', '.join(sorted(missing))})")
            _check_sizes(path, zf, (_META_NAME, _ARRAYS_NAME), MAX_META_BYTES)
            meta = json.loads(_read_member(zf, _META_NAME).decode("utf-8"))
            _check_header(path, meta, kind)
            arrays = _read_npz(path, _read_member(zf, _ARRAYS_NAME))
    except QuadfddError:
        raise
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, KeyError, OSError, RecursionError,
            NotImplementedError, RuntimeError, UnicodeDecodeError) as exc:
        # ValueError covers both bad JSON and an npz entry that would need pickle; RecursionError a
        # deeply nested JSON; NotImplementedError an unsupported compression method
        reason = "nested too deeply" if isinstance(exc, RecursionError) else _one_line(exc)
        raise QuadfddError(f"{path} is a corrupt or unreadable quadfdd bundle ({reason}); "
                           "save the model again") from None
    return meta, arrays


class Saved:
    """``save(path)`` and ``load(path)`` for a model class that defines `BUNDLE_KIND`, ``to_bundle()`` and
    the classmethod ``from_bundle(meta, arrays)`` (which raises `QuadfddError` for a damaged part)."""

    BUNDLE_KIND = ""

    def save(self, path) -> Path:
        """Save the fitted model as a bundle: a zip of JSON and .npz (no pickle); returns its Path."""
        meta, arrays = self.to_bundle()
        return save_bundle(path, self.BUNDLE_KIND, meta, arrays)

    @classmethod
    def load(cls, path):
        """Load a model saved by `save`; a damaged file, another kind or an older layout is refused in one line."""
        meta, arrays = load_bundle(path, cls.BUNDLE_KIND)
        try:
            return cls.from_bundle(meta, arrays)
        except QuadfddError as exc:
            raise QuadfddError(f"{path}: {exc}") from None


def nest(meta: Mapping, arrays: Mapping, parts: Mapping[str, tuple[Mapping, Mapping]]) -> tuple[dict, dict]:
    """A holder's (meta, arrays) with each of its `parts`' (meta, arrays) stored under the part's prefix.

    Parameters
    ----------
    meta, arrays : mapping
        The holder's own meta and arrays.
    parts : mapping of str to (meta, arrays)
        Each part's ``to_bundle()``, by prefix. A part under ``"a/b"`` has its meta at
        ``meta["a"]["b"]`` and its arrays named ``"a/b/<name>"``.

    Returns
    -------
    meta, arrays : dict
        New dicts (the inputs are not changed); `unnest` reads a part back.
    """
    meta, arrays = dict(meta), dict(arrays)
    for prefix, (part_meta, part_arrays) in parts.items():
        *path, last = _split(prefix)
        node = meta
        for key in path:
            node = node.setdefault(key, {})
            if not isinstance(node, dict):
                raise QuadfddError(f"bundle prefix {prefix!r} runs through a value that is not a dict")
        head = f"{prefix}/"
        if last in node or any(key.startswith(head) for key in arrays):
            raise QuadfddError(f"two parts of one bundle are stored under {prefix!r}")
        node[last] = dict(part_meta)
        arrays.update({head + key: value for key, value in part_arrays.items()})
    return meta, arrays


def unnest(prefix: str, meta: Mapping, arrays: Mapping) -> tuple[dict, dict]:
    """The (meta, arrays) of the part that `nest` stored under `prefix` (arrays without the prefix)."""
    node = meta
    for key in _split(prefix):
        node = node.get(key) if isinstance(node, Mapping) else None
    if not isinstance(node, dict):
        raise QuadfddError(f"it holds no {prefix} part")
    head = f"{prefix}/"
    return node, {key[len(head):]: value for key, value in arrays.items() if key.startswith(head)}


def _split(prefix: str) -> list[str]:
    keys = prefix.split("/") if isinstance(prefix, str) else [""]
    if not all(keys):
        raise QuadfddError(f"a bundle prefix must be names joined by '/', got {prefix!r}")
    return keys


def _check_header(path: Path, meta, kind: str) -> None:
    """Refuse a meta.json that is not a quadfdd bundle of `kind` in a readable version."""
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise QuadfddError(f"{path} is not a quadfdd bundle (meta.json has no format "
                           f"{FORMAT!r})")
    version = meta.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise QuadfddError(f"{path} has an unknown bundle format version {version!r}")
    if version > FORMAT_VERSION:
        raise QuadfddError(
            f"{path} was written in bundle format version {version} by quadfdd "
            f"{meta.get('quadfdd_version', '?')}; this quadfdd {__version__} reads up to version "
            f"{FORMAT_VERSION}: upgrade quadfdd to load it")
    if meta.get("kind") != kind:
        found, wanted = KIND_USES.get(meta.get("kind")), KIND_USES.get(kind)
        if found and wanted:  # a model of one command handed to another: say which command each belongs to
            raise QuadfddError(f"{path} is a {found[0]}; use it with {found[1]}. This command needs a {wanted[0]}")
        raise QuadfddError(f"{path} holds a {meta.get('kind')!r}, not a {kind!r}: "
                           "pass a file saved from the matching object")
    layout, remedy = KIND_VERSIONS.get(kind, (1, "save it again"))
    got = meta.get("kind_version", 1)  # files written before layouts were versioned are layout 1
    if not isinstance(got, int) or isinstance(got, bool) or got < 1:
        raise QuadfddError(f"{path} has an unknown {kind} layout version {got!r}")
    if got > layout:
        raise QuadfddError(f"{path} holds a {kind} in layout {got}, written by quadfdd "
                           f"{meta.get('quadfdd_version', '?')}; this quadfdd {__version__} reads up to layout "
                           f"{layout}: upgrade quadfdd to load it")
    if got < layout:
        raise QuadfddError(f"{path} holds a {kind} in the older layout {got} (saved by quadfdd "
                           f"{meta.get('quadfdd_version', '?')}), which this quadfdd no longer reads; {remedy}")


def _storable(key, value) -> np.ndarray:
    """`value` as an array np.load can read back without pickle (strings as unicode)."""
    if not isinstance(key, str) or not key:
        raise QuadfddError(f"bundle array names must be non-empty strings, got {key!r}")
    array = np.asarray(value)
    if array.dtype == object:
        if all(isinstance(v, str) for v in array.flat):
            array = array.astype(str) if array.size else np.empty(array.shape, dtype="U1")
        else:
            raise QuadfddError(f"bundle array {key!r} has dtype object; store numbers or "
                               "strings only (objects would need pickle to load)")
    return array


def _check_sizes(path: Path, zf: zipfile.ZipFile, names, max_first: int) -> None:
    """Refuse members with an unsupported compression or a declared size over the bounds."""
    total = 0
    for k, name in enumerate(names):
        info = zf.getinfo(name)
        if info.compress_type not in _COMPRESSIONS:
            raise QuadfddError(f"{path}: member {name} uses an unsupported compression method "
                               f"({info.compress_type}); save the model again")
        limit = max_first if k == 0 else MAX_ARRAYS_BYTES
        if info.file_size > limit:
            raise QuadfddError(f"{path}: member {name} declares {info.file_size} bytes uncompressed, over "
                               f"the {limit} bytes a quadfdd model may hold; it is not a model saved by quadfdd")
        total += info.file_size
    if total > MAX_META_BYTES + MAX_ARRAYS_BYTES:
        raise QuadfddError(f"{path} declares {total} bytes uncompressed; it is not a model saved by quadfdd")


def _read_member(zf: zipfile.ZipFile, name: str) -> bytes:
    """A member's bytes, never more than its declared size (a lying directory cannot inflate it)."""
    info = zf.getinfo(name)
    with zf.open(info) as member:
        data = member.read(info.file_size + 1)
    if len(data) != info.file_size:
        raise zipfile.BadZipFile(f"member {name} holds {len(data)} bytes, its directory says {info.file_size}")
    return data


def _read_npz(path: Path, blob: bytes) -> dict[str, np.ndarray]:
    """The arrays of an npz, each checked (compression, declared size, dtype) before it is read."""
    from numpy.lib import format as npy

    arrays = {}
    with zipfile.ZipFile(io.BytesIO(blob)) as npz:
        infos = npz.infolist()
        _check_sizes(path, npz, [i.filename for i in infos], MAX_ARRAYS_BYTES)
        for info in infos:
            key = info.filename.removesuffix(".npy")
            with npz.open(info) as fp:
                version = npy.read_magic(fp)
                if version not in ((1, 0), (2, 0)):
                    raise ValueError(f"array {key!r} has an unknown .npy version {version}")
                reader = npy.read_array_header_1_0 if version == (1, 0) else npy.read_array_header_2_0
                shape, fortran, dtype = reader(fp, max_header_size=10000)
                if dtype.hasobject:
                    raise ValueError(f"array {key!r} holds Python objects (would need pickle)")
                if dtype.kind not in ARRAY_KINDS:  # complex, bytes, records, times: reading would drop or misread
                    raise ValueError(f"array {key!r} holds {dtype} values, which no quadfdd model holds")
                nbytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
                if nbytes > info.file_size:
                    raise ValueError(f"array {key!r} declares shape {shape} ({nbytes} bytes) but its entry "
                                     f"holds {info.file_size} bytes")
                data = fp.read(nbytes + 1)
            if len(data) != nbytes:
                raise ValueError(f"array {key!r} holds {len(data)} bytes, its header says {nbytes}")
            array = np.frombuffer(data, dtype=dtype).copy()
            arrays[key] = array.reshape(shape[::-1]).T if fortran else array.reshape(shape)
    return arrays


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:200] or type(exc).__name__
