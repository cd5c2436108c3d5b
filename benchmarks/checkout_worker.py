"""A benchmark script run on another checkout (a baseline) in a worker process, answering one request at a time,
so that a benchmark measures that checkout right after this one, interleaved (the machine's load falls on both
alike). The worker is the same script started with ``--worker DIR``: it imports DIR's package and benchmarks
(`TREE` of the script) and answers each line of its stdin by `serve`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path


def serve(answer) -> None:
    """Answer each request line on stdin with ``answer(request)`` (JSON-able), one ``RESULT`` line each."""
    print("RESULT ready", flush=True)
    for line in sys.stdin:
        print("RESULT " + json.dumps(answer(line.strip())), flush=True)


class CheckoutWorker:
    """`script` run on the checkout `tree` as a worker (``--worker tree`` and `argv`)."""

    def __init__(self, script: Path, tree: Path, argv):
        env = dict(os.environ, PYTHONPATH=str(tree / "src"))
        self.proc = subprocess.Popen([sys.executable, str(script), "--worker", str(tree), *argv],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
        self.commit = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True,
                                     text=True).stdout.strip() or tree.name
        self._answer()  # ready: its set-up done

    def _answer(self):
        for line in self.proc.stdout:
            if line.startswith("RESULT "):
                return None if line[7:].strip() == "ready" else json.loads(line[7:])
        raise RuntimeError(f"the worker on {self.commit} stopped")

    def ask(self, what: str):
        self.proc.stdin.write(what + "\n")
        self.proc.stdin.flush()
        return self._answer()

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=60)
