"""Safe output: refuse paths whose writing would destroy something, and write files atomically.

Every command that writes goes through here: `check_output` before the work (a bad path fails in
a second, not after a long fit), `atomic_write` for each file (a temporary file in the same folder,
synced and renamed over the final name, so an interrupt never leaves half a file under it), and
`report_folder` for report folders (a fresh folder, or one that a previous quadfdd report made).

A refused path is a `UsageError` (exit status 2): the command line names something it cannot write.
"""

from __future__ import annotations

import os
import secrets
import stat
from contextlib import contextmanager
from pathlib import Path

from quadfdd.errors import QuadfddError, UsageError
from quadfdd.io.bundle_format import is_quadfdd_bundle

#: a file of this name marks a folder as a quadfdd report that a new report may overwrite
REPORT_MARKER = ".quadfdd-report"
KINDS = ("model", "dataset", "file")


def check_output(path, inputs=(), kind: str = "file", force: bool = False, option: str = "--out") -> Path:
    """Refuse an output path that is not safe to write; return it as a Path.

    Refused: an empty path; a symlink; anything but a regular file (a device node, a FIFO, a
    socket, a folder); a file that is one of `inputs` (same resolved path or same inode, so a
    hard link or another spelling of the path is caught); a folder that does not exist; and, for
    ``kind="model"``, an existing file that is not a quadfdd model unless `force`.

    Parameters
    ----------
    path : str or path-like
        The output file.
    inputs : iterable of str or path-like
        Files the command reads; the output may be none of them.
    kind : {"model", "dataset", "file"}
        What is written: a model only replaces a model (or anything with `force`).
    force : bool
        Allow replacing an existing regular file that is not a quadfdd model.
    option : str
        The option's name, for messages.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if path is None or str(path).strip() == "":
        raise UsageError(f"{option} is empty; give a file name")
    path = Path(path)
    try:
        info = os.lstat(path)
    except FileNotFoundError:
        info = None
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot inspect it ({exc.strerror or exc})") from None
    if info is not None:
        if stat.S_ISLNK(info.st_mode):
            raise UsageError(f"{option} {path} is a symbolic link; write to a regular file or a new path")
        if not stat.S_ISREG(info.st_mode):
            raise UsageError(f"{option} {path} is {_what(info.st_mode)}, not a regular file; "
                               "write to a regular file or a new path")
        for source in inputs:
            if source is not None and _same_file(path, info, Path(source)):
                raise UsageError(f"{option} {path} is the input {source}: writing it would destroy the "
                                   "input; choose another output path")
        if kind == "model" and not force and not is_quadfdd_bundle(path):
            raise UsageError(f"{option} {path} exists and is not a quadfdd model; choose another path "
                               "or pass --force to replace it")
    parent = path.parent
    if not parent.is_dir():
        raise UsageError(f"the folder {parent} does not exist; create it or choose another {option}")
    return path


def check_report_folder(path, option: str = "--report") -> Path:
    """Refuse a report folder that is not a new or empty folder or a previous quadfdd report."""
    if path is None or str(path).strip() == "":
        raise UsageError(f"{option} is empty; give a folder name")
    path = Path(path)
    if path.is_symlink():
        raise UsageError(f"{option} {path} is a symbolic link; give a real folder or a new path")
    if path.exists():
        if not path.is_dir():
            raise UsageError(f"{option} {path} exists and is not a folder; give a new folder name")
        if any(path.iterdir()) and not _is_report(path):
            raise UsageError(f"{option} {path} is a folder holding other files, not a previous quadfdd "
                               "report; give a new or empty folder")
    elif not path.parent.is_dir():
        raise UsageError(f"the folder {path.parent} does not exist; create it or choose another {option}")
    return path


def report_folder(path, option: str = "--report") -> Path:
    """Check `path` (see `check_report_folder`), create it and mark it as a quadfdd report."""
    path = check_report_folder(path, option)
    try:
        path.mkdir(exist_ok=True)
        (path / REPORT_MARKER).write_text("written by quadfdd; a new report may replace this folder's files\n")
    except OSError as exc:
        raise UsageError(f"cannot write the report folder {path}: {exc.strerror or exc}") from None
    return path


@contextmanager
def atomic_write(path):
    """Yield a temporary path beside `path`; on success sync it and rename it over `path`.

    The temporary file is removed on any exception, KeyboardInterrupt included, so an interrupted
    write leaves neither half a file under the final name nor a stray temporary file.
    """
    path = Path(path)
    tmp = _create_temp(path)
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            tmp.unlink()
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise QuadfddError(f"cannot write {path}: {exc.strerror or exc}") from exc
        raise


def write_text(path, text: str) -> Path:
    """Write `text` (UTF-8) to `path` atomically; returns the path."""
    with atomic_write(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def _is_report(folder: Path) -> bool:
    """A folder marked by `report_folder`, or written by a quadfdd from before the marker."""
    if (folder / REPORT_MARKER).is_file():
        return True
    index = folder / "index.html"
    try:
        with open(index, "rb") as f:
            head = f.read(4096) if index.is_file() and not index.is_symlink() else b""
    except OSError:
        return False
    return head.startswith(b"<!doctype html>") and b"<title>quadfdd" in head


def _create_temp(path: Path) -> Path:
    """A new empty file beside `path`, created with the usual permissions (the umask applies)."""
    if not path.parent.is_dir():
        raise QuadfddError(f"cannot write {path}: the folder {path.parent} does not exist")
    for _ in range(100):
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return tmp
        except FileExistsError:
            continue
        except OSError as exc:
            raise QuadfddError(f"cannot write {path}: {exc.strerror or exc}") from exc
    raise QuadfddError(f"cannot write {path}: no free temporary name in {path.parent}")


def _same_file(path: Path, info: os.stat_result, source: Path) -> bool:
    try:
        other = os.stat(source)
    except OSError:
        return False
    if (info.st_dev, info.st_ino) == (other.st_dev, other.st_ino):
        return True
    return path.resolve() == source.resolve()


def _what(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device node"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "a special file"
