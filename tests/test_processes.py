"""Processes: a killed or interrupted command leaves no process behind, no temporary file and the
previous report intact; Ctrl-C ends a command with one line and status 130.

Each test runs a real `quadfdd` command in a subprocess on small settings, signals it once its worker
processes exist, and polls (bounded) for the outcome. Linux only: descendants are found through /proc.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadfdd.core.output import REPORT_MARKER, STAGING_SUFFIX, staged_report, write_text

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")

ROOT = Path(__file__).resolve().parents[1]
#: an evaluation small enough for a test but with enough units (5) for a process pool
SMALL_EVALUATION = ["evaluate", "--runs", "1", "--seeds", "1", "--severities", "1", "--faults",
                    "A,B,rotor:1,motor:1", "--methods", "paper", "--workers", "2", "-q"]
WAIT_S = 120.0  # generous bounds for a loaded machine; every wait below polls and ends early


def parent_of(pid: int) -> int | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat.rsplit(")", 1)[1].split()[1])


def alive(pid: int) -> bool:
    """Running (a zombie that no one has reaped yet has ended)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def descendants(pid: int) -> set[int]:
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (ppid := parent_of(int(entry.name))) is not None:
            parents[int(entry.name)] = ppid
    out, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, pp in parents.items() if pp in frontier} - out
        out |= frontier
    return {p for p in out if alive(p)}


def wait_for(condition, what: str, timeout: float = WAIT_S):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"{what}: not within {timeout:.0f} s")


def start(args, cwd) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen([sys.executable, "-m", "quadfdd", *args], cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def previous_report(folder: Path) -> Path:
    """A finished report at `folder` (written the way every report is), to be kept by a failed run."""
    with staged_report(folder) as staging:
        write_text(staging / "index.html", "the previous report")
    return folder


def temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.endswith(".tmp") or p.name.endswith(STAGING_SUFFIX)]


def killed_with_workers(args, cwd, workers: int) -> set[int]:
    """Start `args`, SIGKILL it once it has `workers` descendants; returns them."""
    proc = start(args, cwd)
    try:
        children = wait_for(lambda: (d := descendants(proc.pid)) and len(d) >= workers and d,
                            f"{args[0]} starting {workers} worker(s)")
        proc.kill()
        proc.wait(timeout=WAIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    return children


def test_killed_evaluate_leaves_no_worker(tmp_path):
    report = previous_report(tmp_path / "R")
    children = killed_with_workers([*SMALL_EVALUATION, "--out", "R"], tmp_path, workers=2)
    wait_for(lambda: not any(alive(p) for p in children), "the killed evaluation's workers ending")
    assert (report / "index.html").read_text() == "the previous report"
    assert temporaries(tmp_path) == []


def test_killed_reproduce_leaves_no_process_and_the_previous_report(tmp_path):
    report = previous_report(tmp_path / "R")
    # the evaluation's worker
    children = killed_with_workers(["reproduce", "--out", "R", "-q"], tmp_path, workers=1)
    wait_for(lambda: not any(alive(p) for p in children), "the killed reproduce's children ending")
    assert (report / "index.html").read_text() == "the previous report"
    assert sorted(p.name for p in report.iterdir()) == [REPORT_MARKER, "index.html"]
    # what the killed run left in its hidden folder, the next report written there removes
    left = [p for p in tmp_path.iterdir() if p.name.endswith(STAGING_SUFFIX)]
    previous_report(tmp_path / "R")
    assert not any(p.exists() for p in left) and temporaries(tmp_path) == []


def test_ctrl_c_while_python_exits_is_one_line_and_130(tmp_path):
    # the command is done; the interrupt comes while the interpreter shuts down (an exit handler here)
    code = ("import atexit, os, signal, sys, time\n"
            "atexit.register(lambda: (os.kill(os.getpid(), signal.SIGINT), time.sleep(30)))\n"
            "sys.argv = ['quadfdd', '--version']\n"
            "from quadfdd.cli import run\n"
            "run()\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=WAIT_S)
    assert done.returncode == 130, done
    assert done.stdout.startswith("quadfdd, version") and done.stderr == "Error: interrupted\n"


def interrupted(proc, ready, send=lambda p: p.send_signal(signal.SIGINT)):
    """(what `ready()` returned, `proc`'s stderr): wait for the command with `ready`, interrupt it with
    `send`, wait for its end; a process still running after the wait is killed."""
    try:
        got = ready()
        send(proc)
        _, err = proc.communicate(timeout=WAIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    return got, err


@pytest.mark.parametrize("args, workers", [(SMALL_EVALUATION, 2), (["reproduce", "-q"], 1)],
                         ids=["evaluate", "reproduce"])
def test_ctrl_c_ends_a_command_with_one_line_and_130(tmp_path, args, workers):
    args = [*args, "--out", "R"]
    proc = start(args, tmp_path)
    children, err = interrupted(proc, lambda: wait_for(
        lambda: (d := descendants(proc.pid)) and len(d) >= workers and d, "workers starting"))
    assert proc.returncode == 130, err
    assert err.splitlines() == ["Error: interrupted"], err
    wait_for(lambda: not any(alive(p) for p in children), "the interrupted command's workers ending")
    assert not (tmp_path / "R").exists() and temporaries(tmp_path) == []


def test_ctrl_c_in_a_terminal_during_fleet_on_dask_is_one_line(tmp_path):
    pytest.importorskip("distributed")
    pytest.importorskip("pyulog")
    import flight_sim as fs

    for k in range(2):
        fs.write_hover_ulog(tmp_path / f"log{k}.ulg", 30 + k)
    proc = start(["fleet", "log*.ulg", "--scheduler", "local", "--workers", "2", "-q"], tmp_path)
    children, err = interrupted(
        proc, lambda: wait_for(lambda: (d := descendants(proc.pid)) and len(d) >= 3 and d, "the cluster starting"),
        lambda p: os.killpg(p.pid, signal.SIGINT))  # as a terminal's Ctrl-C: every process of the command
    assert proc.returncode == 130, err
    assert err.splitlines() == ["Error: interrupted"], err
    wait_for(lambda: not any(alive(p) for p in children), "the cluster's processes ending")


def test_an_interrupt_dropped_by_c_code_is_raised_again(tmp_path):
    """A Ctrl-C that lands in a C callback (numba's compiler through ctypes) is dropped by Python,
    which would print "Exception ignored" and a traceback; the command line says nothing of it, raises
    it again, and the command still ends with its one line and 130."""
    script = tmp_path / "dropping.py"
    script.write_text(
        "import ctypes, time\n"
        "from quadfdd import cli\n"
        "@ctypes.CFUNCTYPE(None)\n"
        "def callback():\n"
        "    print('ready', flush=True)\n"
        "    time.sleep(60)\n"
        "def dropping():\n"
        "    callback()  # the interrupt lands in the callback, and ctypes drops it\n"
        "    time.sleep(60)\n"
        "cli.main = dropping\n"
        "cli.run()\n")
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    ready, err = interrupted(proc, lambda: proc.stdout.readline().strip())
    assert ready == "ready"
    assert proc.returncode == 130 and err == "Error: interrupted\n", err


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_evaluate_on_a_terminal_leaves_no_process_when_killed(tmp_path, sig):
    """On a terminal `evaluate` draws a progress bar fed through a manager process, beside its 2 workers:
    killed or terminated, the command leaves none of the three behind (the manager was an orphan)."""
    import pty
    import threading

    master, slave = pty.openpty()
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    args = [a for a in SMALL_EVALUATION if a != "-q"] + ["--seeds", "2"]
    proc = subprocess.Popen([sys.executable, "-m", "quadfdd", *args], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=slave, start_new_session=True)
    os.close(slave)

    def drain():  # the bar must never wait for a full terminal
        try:
            while os.read(master, 4096):
                pass
        except OSError:
            pass

    threading.Thread(target=drain, daemon=True).start()
    try:
        children = wait_for(lambda: (d := descendants(proc.pid)) and len(d) >= 3 and d,
                            "evaluate starting its manager and 2 workers", timeout=2 * WAIT_S)
        proc.send_signal(sig)
        proc.wait(timeout=WAIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stdout.close()
    wait_for(lambda: not any(alive(p) for p in children), "the manager and the workers ending")
    os.close(master)
