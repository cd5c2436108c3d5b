"""Safe output: refuse paths whose writing would destroy something, and write files atomically.

Every command that writes goes through here: `check_output` before the work (a bad path fails in
a second, not after a long fit), `atomic_write` for each file (a temporary file in the same folder,
synced and renamed over the final name, so an interrupt never leaves half a file under it), and
`staged_report` for report folders: a report is written whole into a fresh hidden folder beside its
name and put in place in one rename, so an interrupted report leaves the previous one as it was (what a
killed run leaves in its hidden folder, the next report written beside it removes).

A refused path is a `UsageError` (exit status 2): the command line names something it cannot write.
"""

from __future__ import annotations

import functools
import os
import secrets
import shutil
import stat
import sys
from contextlib import contextmanager
from pathlib import Path

from quadfdd.core.bundle_format import is_quadfdd_bundle
from quadfdd.core.errors import QuadfddError, UsageError
from quadfdd.core.terminal import printable

#: a file of this name marks a folder as a quadfdd report that a new report may overwrite
REPORT_MARKER = ".quadfdd-report"
#: the ending of a report folder being written (`staged_report`): ``.NAME.PID-TOKEN.partial``
STAGING_SUFFIX = ".partial"
_NAME_MAX = 255  # bytes of one file name on the usual file systems (ext4, xfs, btrfs, tmpfs, APFS)
KINDS = ("model", "dataset", "file")


def check_output(path, inputs=(), kind: str = "file", force: bool = False, option: str = "--out") -> Path:
    """Refuse an output path that is not safe to write; return it as a Path.

    Refused: an empty path; a symlink; anything but a regular file (a device node, a FIFO, a
    socket, a folder); a file that is one of `inputs` (same resolved path or same inode, so a
    hard link or another spelling of the path is caught); a folder that does not exist; for
    ``kind="model"``, an existing file that is not a quadfdd model unless `force`; and for the other
    kinds (a dataset, a recorded stream: nothing tells a previous output from a user's own file) any
    existing file unless `force`.

    Parameters
    ----------
    path : str or path-like
        The output file.
    inputs : iterable of str or path-like
        Files the command reads; the output may be none of them.
    kind : {"model", "dataset", "file"}
        What is written: a model only replaces a model (or anything with `force`), a dataset or a
        file replaces nothing without `force`.
    force : bool
        Allow replacing an existing regular file (for a model: one that is not a quadfdd model).
    option : str
        The option's name, for messages.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if path is None or str(path).strip() == "":
        raise UsageError(f"{option} is empty; give a file name")
    path = _checked_name(Path(path), option)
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
        if kind != "model" and not force:
            raise UsageError(f"{option} {path} exists; choose another path or pass --force to replace it")
    parent = path.parent
    if not parent.is_dir():
        raise UsageError(f"the folder {parent} does not exist; create it or choose another {option}")
    _check_writable(path, option)
    return path


def check_report_folder(path, option: str = "--report", inputs=()) -> Path:
    """Refuse a report folder that is not a new or empty folder or a previous quadfdd report, or that
    holds one of `inputs` (the files the command reads, and its other outputs): a new report replaces
    the folder whole, and everything in it would go with the old report."""
    if path is None or str(path).strip() == "":
        raise UsageError(f"{option} is empty; give a folder name")
    path = _checked_name(Path(path), option)
    try:
        os.lstat(path)
    except FileNotFoundError:
        pass
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot inspect it ({exc.strerror or exc})") from None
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
    for source in inputs:
        if source is not None and _inside(Path(source), path):
            raise UsageError(f"{option} {path} holds {source}, which this command reads or writes: a new report "
                             f"replaces the folder whole and {Path(source).name} would go with it; choose another "
                             f"{option} folder")
    _check_writable(path, option)
    return path


def _inside(source: Path, folder: Path) -> bool:
    """Whether `source` (as spelled, or the file it resolves to) lies in `folder` (or is it)."""
    def spellings(p):
        out = {Path(os.path.abspath(p))}
        try:
            out.add(p.resolve())
        except (OSError, RuntimeError):  # a symlink loop: its spelling is what there is
            pass
        return out

    folders = spellings(folder)
    return any(f == s or f in s.parents for s in spellings(source) for f in folders)


def _checked_name(path: Path, option: str) -> Path:
    """Refuse a name too long for a file system, before anything is asked of the system."""
    if len(os.fsencode(path.name)) > _NAME_MAX:
        raise UsageError(f"{option} {path.name[:40]}...: the name is {len(os.fsencode(path.name))} bytes, more than "
                         f"the {_NAME_MAX} a file name may have; choose a shorter name")
    return path


def _check_writable(path: Path, option: str) -> None:
    """Refuse, before any work, a folder this process cannot write in (read-only, not ours): a probe
    file is created there and removed."""
    probe = path.with_name(f".quadfdd-probe.{secrets.token_hex(4)}")
    try:
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot write in {path.parent} ({exc.strerror or exc}); "
                         "choose a folder you can write") from None
    os.unlink(probe)


def report_folder(path, option: str = "--report") -> Path:
    """Check `path` (see `check_report_folder`), create it and mark it as a quadfdd report."""
    path = check_report_folder(path, option)
    try:
        path.mkdir(exist_ok=True)
        (path / REPORT_MARKER).write_text("written by quadfdd; a new report replaces this folder\n")
    except OSError as exc:
        raise UsageError(f"cannot write the report folder {path}: {exc.strerror or exc}") from None
    return path


_STAGING: set = set()  # the staging folders this process is writing (a nested `staged_report` reuses them)


@contextmanager
def staged_report(path, option: str = "--report"):
    """Yield a fresh folder to write a report into; on success it replaces `path` whole.

    The folder is hidden beside `path` (``.NAME.PID-TOKEN.partial``), so the rename that puts it in
    place never crosses a file system; the previous report stays under `path` until then and is removed
    after. On an exception (an interrupt included) the fresh folder is removed; a killed run's folder is
    removed by the next report written in the same place. Inside another `staged_report` of the same
    folder this yields that folder unchanged.
    """
    if Path(path) in _STAGING:
        yield Path(path)
        return
    path = check_report_folder(path, option)
    _remove_stale_staging(path.parent)
    staging = _staging_name(path, f"{os.getpid()}-{secrets.token_hex(4)}")
    try:
        staging.mkdir()
    except OSError as exc:
        raise UsageError(f"cannot write the report folder {path}: {exc.strerror or exc}") from None
    _STAGING.add(staging)
    try:
        report_folder(staging, option)
        yield staging
        _put_in_place(staging, path)
    finally:
        _STAGING.discard(staging)
        shutil.rmtree(staging, ignore_errors=True)


def writes_report(option: str = "--report"):
    """Decorate a function ``f(out, ...)`` that writes a report into the folder `out`: it writes into a
    `staged_report` instead, and a path it returns inside that folder is returned under `out`."""
    def decorate(write):
        @functools.wraps(write)
        def staged(out, *args, **kwargs):
            with staged_report(out, option) as folder:
                result = write(folder, *args, **kwargs)
            return Path(out) / result.name if isinstance(result, Path) and result.parent == folder else result
        return staged
    return decorate


def _staging_name(path: Path, tag: str) -> Path:
    """``.NAME.TAG.partial`` beside `path`, NAME cut so that the whole stays a valid file name."""
    room = _NAME_MAX - len(os.fsencode(f"..{tag}{STAGING_SUFFIX}"))
    name = os.fsdecode(os.fsencode(path.name)[:room])
    return path.with_name(f".{name}.{tag}{STAGING_SUFFIX}")


def _remove_stale_staging(folder: Path) -> None:
    """Remove the staging folders of reports whose writer is no longer running (killed mid-report)."""
    try:
        candidates = [p for p in folder.iterdir() if p.name.startswith(".") and p.name.endswith(STAGING_SUFFIX)]
    except OSError:
        return
    for p in candidates:
        try:
            pid = int(p.name[:-len(STAGING_SUFFIX)].rsplit(".", 1)[1].split("-")[0])
        except (IndexError, ValueError):
            continue
        if not _running(pid) and p.is_dir() and not p.is_symlink() and (p / REPORT_MARKER).is_file():
            shutil.rmtree(p, ignore_errors=True)


def _running(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process: it exists
        return True
    return True


def _put_in_place(staging: Path, path: Path) -> None:
    """Rename folder `staging` to `path`; a previous folder there is swapped out in the same step where
    the system can (Linux ``renameat2(RENAME_EXCHANGE)``), else renamed aside first, then removed."""
    try:
        if not path.exists():
            os.rename(staging, path)
            return
        if _exchange(staging, path):
            return  # `staging` now holds the previous report, removed by the caller
        aside = _staging_name(path, f"{os.getpid()}-{secrets.token_hex(4)}")
        os.rename(path, aside)
        os.rename(staging, path)
        shutil.rmtree(aside, ignore_errors=True)
    except OSError as exc:
        raise QuadfddError(f"cannot put the report in place at {path}: {exc.strerror or exc}") from exc


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux renameat2 with RENAME_EXCHANGE); False where unavailable."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):  # a C library without renameat2 (glibc < 2.28, some others)
        return False
    at_fdcwd, rename_exchange = -100, 2
    return renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0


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
        tmp.write_text(printable(text, keep="\n\t"), encoding="utf-8")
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
    room = _NAME_MAX - len("." + ".12345678.tmp")  # the name is cut so that the temporary name is a valid one
    name = os.fsdecode(os.fsencode(path.name)[:room])
    for _ in range(100):
        tmp = path.with_name(f".{name}.{secrets.token_hex(4)}.tmp")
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
