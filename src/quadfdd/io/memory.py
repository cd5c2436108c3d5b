"""How much memory reading an input will take, estimated before reading, and the limit it must fit.

The limit is `DEFAULT_LIMIT_BYTES` (4 GB), or the environment variable ``QUADFDD_MEMORY_LIMIT``
(bytes, or a number with K, M, G or T, powers of 1000: ``QUADFDD_MEMORY_LIMIT=12G``), or the ``max_memory`` a
reader is given (the command line's ``--max-memory``). An input whose estimate exceeds it is refused
with the estimate in the message, before any work.

Flight logs: the peak of `quadfdd.io.logs.read_log` grows linearly with the file; `LOG_PEAK_PER_BYTE`
holds, per format, the peak resident memory per byte of file measured on generated logs ten times
the size of the shared real ones (``benchmarks/log_memory.py`` prints it; the slow test
``tests/test_log_scale.py`` asserts it), rounded up.
"""

from __future__ import annotations

import os
import re

from quadfdd.errors import QuadfddError, UsageError

DEFAULT_LIMIT_BYTES = 4 * 10**9
ENV = "QUADFDD_MEMORY_LIMIT"
#: peak memory of reading a log, per byte of the file (see the module docstring)
LOG_PEAK_PER_BYTE = {"tlog": 10.0, "ulog": 4.0, "dataflash": 8.0}
_UNITS = {"": 1, "K": 10**3, "M": 10**6, "G": 10**9, "T": 10**12}


def parse_size(text, what: str = ENV) -> int:
    """Bytes from ``12G``, ``500M``, ``1.5T`` or a plain number."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([KMGT]?)B?\s*", str(text), flags=re.I)
    if not m or float(m.group(1)) <= 0:
        raise UsageError(f"{what} must be a size such as 8G, 500M or a number of bytes, got {text!r}")
    return int(float(m.group(1)) * _UNITS[m.group(2).upper()])


def memory_limit(max_memory=None) -> int:
    """The limit in bytes: `max_memory` (bytes or a size text), else ``$QUADFDD_MEMORY_LIMIT``, else the default."""
    if max_memory is not None:
        return parse_size(max_memory, "max_memory") if isinstance(max_memory, str) else int(max_memory)
    if os.environ.get(ENV):
        return parse_size(os.environ[ENV])
    return DEFAULT_LIMIT_BYTES


def size_text(n: float) -> str:
    """1.5 GB, 300 MB, ..."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{int(n)} bytes"


def check_memory(what: str, estimate: float, max_memory=None, option: str = "--max-memory") -> None:
    """Refuse `what` when its `estimate` (bytes) exceeds the limit, saying both and how to raise it
    (`option`, the command-line option that sets the limit, if there is one, and the environment)."""
    limit = memory_limit(max_memory)
    if estimate > limit:
        how = f"{option} or {ENV}" if option else ENV
        raise QuadfddError(
            f"{what} would need about {size_text(estimate)} of memory, more than the limit of {size_text(limit)}; "
            f"raise the limit with {how} (e.g. {ENV}=16G) if the machine has it")


def log_estimate(path, fmt: str) -> float:
    """Estimated peak memory (bytes) of reading the flight log at `path` of format `fmt`."""
    return os.path.getsize(path) * LOG_PEAK_PER_BYTE[fmt]
