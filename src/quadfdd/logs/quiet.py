"""Silence what third-party parsers print while they read a damaged file.

pyulog prints corruption notes; pymavlink's DataFlash indexer (a C extension) printf()s one
"bad header" line per byte it cannot place, straight to file descriptor 1, past ``sys.stdout``. A user
should see one clear QuadfddError instead, so both levels are redirected to the null device.

Output streams belong to the whole process, so the redirection is shared: the first thread to enter
installs it, the last one to leave restores what was there (threads of a Dask worker may read logs
at the same time; nesting per thread would restore in the wrong order).
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import threading

_lock = threading.Lock()
_depth = 0
_saved: dict = {}


def _flush_c_stdio() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):  # no C runtime handle (e.g. some Windows builds)
        pass


def _install() -> None:
    _saved["py"] = (sys.stdout, sys.stderr)
    sys.stdout, sys.stderr = io.StringIO(), io.StringIO()
    try:
        for stream in _saved["py"]:
            stream.flush()
        fds = (os.dup(1), os.dup(2))
    except (OSError, AttributeError, ValueError):  # no real descriptors: Python-level silence only
        return
    _flush_c_stdio()  # what C printed before belongs on the real stdout
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.dup2(null, 2)
    _saved["fd"] = (*fds, null)


def _restore() -> None:
    fds = _saved.pop("fd", None)
    if fds is not None:
        _flush_c_stdio()  # C buffers still hold text meant for the null device
        os.dup2(fds[0], 1)
        os.dup2(fds[1], 2)
        for fd in fds:
            os.close(fd)
    sys.stdout, sys.stderr = _saved.pop("py")


@contextlib.contextmanager
def silenced_output():
    """Within the block, nothing printed by Python or C code reaches stdout or stderr."""
    global _depth
    with _lock:
        if _depth == 0:
            _install()
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                _restore()
