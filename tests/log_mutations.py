"""Seeded, bounded mutations of flight logs, read in this process under a memory limit; one JSON line
per mutation. Run by tests/test_log_mutations.py as a subprocess (and usable by hand):

    python tests/log_mutations.py SPEC.json

SPEC: {"memory_bytes": int, "timeout_s": float, "workdir": str,
       "logs": [{"path": str, "seed": int, "truncations": int, "flips": int}, ...]}

Each output line: {"log", "mutation", "outcome": "result" | "error" | "traceback" | "timeout", "message"}.
"""

from __future__ import annotations

import json
import random
import resource
import signal
import sys
import traceback
from pathlib import Path


def mutations(data: bytes, seed: int, truncations: int, flips: int):
    """(label, bytes): `truncations` cuts at random lengths, then `flips` copies with 1-16 random bytes
    replaced; reproducible from `seed`."""
    rng = random.Random(seed)
    for _ in range(truncations):
        cut = rng.randrange(len(data))
        yield f"cut at {cut}", data[:cut]
    for _ in range(flips):
        out = bytearray(data)
        where = []
        for _ in range(rng.choice((1, 1, 2, 4, 16))):
            i = rng.randrange(len(out))
            out[i] = rng.randrange(256)
            where.append(i)
        yield f"bytes {where} replaced", bytes(out)


class _Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise _Timeout


def run(spec: dict) -> None:
    resource.setrlimit(resource.RLIMIT_AS, (spec["memory_bytes"], spec["memory_bytes"]))
    from quadfdd.core.errors import QuadfddError
    from quadfdd.logs.read import read_log

    signal.signal(signal.SIGALRM, _alarm)
    workdir = Path(spec["workdir"])
    for entry in spec["logs"]:
        source = Path(entry["path"])
        target = workdir / f"mutated{source.suffix}"
        for label, data in mutations(source.read_bytes(), entry["seed"], entry["truncations"], entry["flips"]):
            target.write_bytes(data)
            record = {"log": source.name, "mutation": label}
            signal.setitimer(signal.ITIMER_REAL, spec["timeout_s"])
            try:
                log = read_log(target)
                record.update(outcome="result", message=f"{log.meta['n_samples']} samples")
            except QuadfddError as exc:
                record.update(outcome="error", message=str(exc))
            except _Timeout:
                record.update(outcome="timeout", message=f"more than {spec['timeout_s']} s")
            except Exception as exc:  # noqa: BLE001 - what the test looks for
                frame = traceback.extract_tb(exc.__traceback__)[-1]
                record.update(outcome="traceback",
                              message=f"{type(exc).__name__}: {exc} at {frame.filename}:{frame.lineno}")
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
            print(json.dumps(record), flush=True)


if __name__ == "__main__":
    run(json.loads(Path(sys.argv[1]).read_text()))
