"""Hypothesis fuzz targets for the three flight-log readers, for long runs outside CI.

Each target starts from a small synthetic log of its format (tests/synthetic_logs.py) and lets
hypothesis cut it and overwrite bytes; reading must give a result or a one-line `QuadfddError`,
never another exception. The process runs under a memory limit, so an unbounded allocation fails
as a MemoryError (reported) instead of taking the machine down.

    PYTHONPATH=src python benchmarks/fuzz_readers.py --examples 2000 [--format ulg|bin|tlog]
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import synthetic_logs as syn  # noqa: E402
from quadfdd.core.errors import QuadfddError  # noqa: E402
from quadfdd.logs.read import read_log  # noqa: E402

WRITERS = {"ulg": syn.write_ulog, "bin": syn.write_dataflash, "tlog": lambda p: syn.write_tlog(p, setpoint=True)}


def target(fmt: str, workdir: Path, examples: int):
    """The hypothesis test of one reader."""
    seed = WRITERS[fmt](workdir / f"seed.{fmt}").read_bytes()
    mutated = workdir / f"mutated.{fmt}"

    @settings(max_examples=examples, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(cut=st.integers(0, len(seed)),
           edits=st.lists(st.tuples(st.integers(0, len(seed) - 1), st.integers(0, 255)), max_size=16))
    def read_mutated(cut, edits):
        data = bytearray(seed)
        for i, b in edits:
            data[i] = b
        mutated.write_bytes(bytes(data[:cut] if cut < len(seed) // 2 else data))
        try:
            read_log(mutated)
        except QuadfddError as exc:
            assert "\n" not in str(exc), str(exc)

    return read_mutated


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=500)
    parser.add_argument("--format", choices=sorted(WRITERS), action="append")
    parser.add_argument("--memory-gb", type=float, default=2.0)
    args = parser.parse_args()
    limit = int(args.memory_gb * (1 << 30))
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    failed = 0
    with tempfile.TemporaryDirectory() as tmp:
        for fmt in args.format or sorted(WRITERS):
            try:
                target(fmt, Path(tmp), args.examples)()
                print(f"{fmt}: {args.examples} examples, no failure")
            except Exception as exc:  # noqa: BLE001 - hypothesis re-raises the shrunk failure
                failed += 1
                print(f"{fmt}: FAILED {type(exc).__name__}: {exc}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
