"""A recorded flight through `quadfdd replay` into `quadfdd live`, for tests that compare live with
offline scoring.

`replay_into_live` is deterministic: the replay writes the stream to a MAVLink telemetry log
(``quadfdd replay LOG stream.tlog``: the packets a link would carry, sequence numbers and all) and
``quadfdd live stream.tlog --json`` reads it as the recorded stream, through pymavlink's parser, the
vehicle filter, the sample assembler and `LiveMonitor`; no datagram can be lost or late.
`live_over_udp` runs the same two commands as processes over real UDP sockets on 127.0.0.1.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

from click.testing import CliRunner

from quadfdd.cli import main

SRC = Path(__file__).resolve().parents[1] / "src"


def replay_into_live(log_path, model_path, workdir, *live_args, replay_args=()) -> list[dict]:
    """The JSON objects ``quadfdd live --json`` printed for `log_path` replayed (events, then the summary).

    Parameters
    ----------
    log_path, model_path : path-like
        A flight log (.ulg, .bin, .tlog) and a model saved by ``quadfdd log --train ... --save``.
    workdir : path-like
        Where the replayed stream (``<log name>.replay.tlog``) is written.
    *live_args : str
        More options of ``quadfdd live`` (e.g. ``--system``, ``--verdict-samples``).
    replay_args : sequence of str
        More options of ``quadfdd replay``: ``("--rate", model.rate_hz_)`` sends the log on the time base
        ``quadfdd log --model`` reads it on (the model's rate), rather than the log's own.

    Raises
    ------
    AssertionError
        When either command fails (its output in the message).
    """
    stream = Path(workdir) / f"{Path(log_path).name}.replay.tlog"
    runner = CliRunner()
    out = runner.invoke(main, ["replay", str(log_path), str(stream), *map(str, replay_args)])
    assert out.exit_code == 0, out.output
    out = runner.invoke(main, ["live", str(stream), "--model", str(model_path), "--json", *map(str, live_args)])
    assert out.exit_code == 0, out.output
    return [json.loads(line) for line in out.stdout.splitlines()]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def quadfdd_process(*args, **kwargs) -> subprocess.Popen:
    """``python -m quadfdd ARGS`` with this checkout's package, stdout and stderr piped."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, "-m", "quadfdd", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, **kwargs)


def start_live(model_path, *live_args, wait_s: float = 120.0):
    """``quadfdd live udpin:127.0.0.1:PORT --model M --json`` as a process, returned once its port is
    bound (it says "listening on" on stderr); (process, port, stderr lines so far)."""
    port = free_udp_port()
    proc = quadfdd_process("live", f"udpin:127.0.0.1:{port}", "--model", model_path, "--json", "--wait", wait_s,
                           *live_args)
    lines = []
    for line in proc.stderr:  # bounded: the process exits (closing stderr) at the latest after --wait
        lines.append(line)
        if line.startswith("listening on"):
            return proc, port, lines
    proc.wait(timeout=60)
    raise AssertionError(f"quadfdd live did not start: {''.join(lines)}")


def finish(proc, lines, timeout: float = 300.0) -> tuple[list[dict], str]:
    """Wait for a `start_live` process; (the JSON objects it printed, its stderr)."""
    rest = []
    reader = threading.Thread(target=lambda: rest.extend(proc.stderr), daemon=True)
    reader.start()
    stdout = proc.stdout.read()
    proc.wait(timeout=timeout)
    reader.join(timeout=10)
    stderr = "".join(lines + rest)
    assert proc.returncode == 0, stderr
    return [json.loads(line) for line in stdout.splitlines()], stderr


def live_over_udp(log_path, model_path, *live_args, speed: float = 4.0, replay_args=()) -> tuple[list[dict], str]:
    """``quadfdd replay LOG udpout:127.0.0.1:PORT --speed X`` into ``quadfdd live udpin:...`` (two
    processes, the receiver bound first); (what live printed as JSON, replay's output). What arrives
    depends on the machine: a datagram the receiver could not take in time is lost, and counted."""
    proc, port, lines = start_live(model_path, "--timeout", 3, *live_args)
    replay = quadfdd_process("replay", log_path, f"udpout:127.0.0.1:{port}", "--speed", speed, *replay_args)
    replay_out, replay_err = replay.communicate(timeout=600)
    assert replay.returncode == 0, replay_err
    events, _ = finish(proc, lines)
    return events, replay_out + replay_err
