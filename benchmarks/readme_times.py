"""The times the README quotes, measured as a user meets them: fresh processes, the load beside each.

    PYTHONPATH=src python3 benchmarks/readme_times.py [--repeat 2] [--suite] [--readme README.md]

Rows: the first `quadfdd reproduce` after an install (numba compiles the kernels: a fresh, empty
NUMBA_CACHE_DIR), `quadfdd reproduce` again (the kernels cached), `quadfdd reproduce --seeds 2`,
`quadfdd evaluate` with its defaults, and with ``--suite`` the test suite as the README runs it
(``python -m pytest``, the default, and ``python -m pytest -m slow``, what CI adds). Each row gives
the wall time (the best of `--repeat` for the warm commands), and the 1-minute load average before and
after: on a shared machine the load is part of the number. With ``--readme`` the table replaces the
text between the ``<!-- tables:times -->`` markers (which must hold at least an empty line). Asserts
nothing.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))


def timed(args: list[str], env_extra: dict | None = None, cwd: Path | None = None) -> dict:
    """Wall time of one fresh process and the load average before and after it. Python's bytecode cache is
    written and read (a machine may set PYTHONDONTWRITEBYTECODE; pip compiles an installed package's
    bytecode, so a user's command does not compile its modules each time)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""),
           **(env_extra or {})}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, *args], env=env, cwd=cwd or ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    tail = (done.stdout + done.stderr).strip().splitlines()[-1:] or [""]
    return {"wall": wall, "load": (load0, os.getloadavg()[0]), "ok": done.returncode == 0, "tail": tail[0]}


def best(runs: list[dict]) -> dict:
    return min(runs, key=lambda r: r["wall"])


def row(what: str, r: dict, note: str = "") -> str:
    lo, hi = r["load"]
    status = "" if r["ok"] else f" (failed: {r['tail'][:80]})"
    return f"| {what} | {r['wall']:.1f} s{status} | {lo:.1f} / {hi:.1f} | {note} |"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--suite", action="store_true", help="Also time the test suite (default and -m slow).")
    ap.add_argument("--readme", type=Path, default=None)
    args = ap.parse_args(argv)
    lines = ["| what | wall time | load before / after | |", "|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cold = timed(["-m", "quadfdd", "reproduce", "--out", str(tmp / "r0"), "-q"],
                     {"NUMBA_CACHE_DIR": str(tmp / "numba")})
        lines.append(row("`quadfdd reproduce`, the first run after an install", cold,
                         "numba compiles the kernels (an empty cache)"))
        print(lines[-1], flush=True)
        warm = best([timed(["-m", "quadfdd", "reproduce", "--out", str(tmp / f"r{k + 1}"), "-q"],
                           {"NUMBA_CACHE_DIR": str(tmp / "numba")}) for k in range(args.repeat)])
        lines.append(row("`quadfdd reproduce`", warm, f"best of {args.repeat}, the kernels cached"))
        print(lines[-1], flush=True)
        seeds = timed(["-m", "quadfdd", "reproduce", "--out", str(tmp / "rs"), "--seeds", "2", "-q"],
                      {"NUMBA_CACHE_DIR": str(tmp / "numba")})
        lines.append(row("`quadfdd reproduce --seeds 2`", seeds, "the report and seeds 0..1"))
        print(lines[-1], flush=True)
        ev = best([timed(["-m", "quadfdd", "evaluate", "-q", "--json"], {"NUMBA_CACHE_DIR": str(tmp / "numba")})
                   for _ in range(args.repeat)])
        lines.append(row("`quadfdd evaluate` (defaults: 2 seeds)", ev, f"best of {args.repeat}"))
        print(lines[-1], flush=True)
    if args.suite:
        for what, extra in (("`python -m pytest` (the default run)", []),
                            ("`python -m pytest -m slow` (the long end-to-end tests CI adds)", ["-m", "slow"])):
            lines.append(row(what, timed(["-m", "pytest", "-q", "-p", "no:cacheprovider", *extra]), "once"))
            print(lines[-1], flush=True)
    cores = os.cpu_count()
    body = "\n".join(lines) + (
        f"\n\nMeasured by `benchmarks/readme_times.py` on {cores} cores shared with other jobs (this run at nice "
        f"{os.nice(0)}): the load average (1 min) before and after each command is part of its time (a load of 2 "
        "on 2 cores is a busy machine).")
    print(body)
    if args.readme:
        from readme_tables import replace_sections

        replace_sections(args.readme, {"times": body})


if __name__ == "__main__":
    main()
