"""Parser silencing: C-level and Python-level output vanish inside, everything is restored after,
also when threads overlap."""

from __future__ import annotations

import ctypes
import sys
import threading

from quadfdd.logs.quiet import silenced_output

LIBC = ctypes.CDLL(None)


def c_print(text: str) -> None:
    LIBC.printf(text.encode())  # buffered by C stdio, like pymavlink's indexer


def test_c_and_python_output_are_silenced_then_restored(capfd):
    print("before")
    with silenced_output():
        print("python inside")
        c_print("c inside\n")
        print("to stderr inside", file=sys.stderr)
    LIBC.fflush(None)  # whatever C still buffered would surface now, in the captured stdout
    print("after")
    out, err = capfd.readouterr()
    assert "inside" not in out and "inside" not in err
    assert "before" in out and "after" in out


def test_overlapping_threads_restore_the_streams(capfd):
    original = sys.stdout, sys.stderr
    inside, release = threading.Barrier(2), threading.Event()

    def worker(wait_for_release):
        with silenced_output():
            inside.wait(timeout=5)
            if wait_for_release:
                release.wait(timeout=5)
            print("worker")

    first = threading.Thread(target=worker, args=(True,))
    second = threading.Thread(target=worker, args=(False,))
    first.start(), second.start()
    second.join(timeout=5)  # leaves while the first is still inside
    release.set()
    first.join(timeout=5)
    assert (sys.stdout, sys.stderr) == original
    print("visible")
    out, _ = capfd.readouterr()
    assert "worker" not in out and "visible" in out
