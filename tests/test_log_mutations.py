"""Truncated and byte-flipped logs of the three formats: a clear one-line error or a result, never a
traceback, a hang or an exhausted memory. Each group of mutations is read in one subprocess under a
memory limit (RLIMIT_AS) and a per-read timeout (tests/log_mutations.py); seeded, so reproducible.
Sized for CI (about 30 s of CPU); benchmarks/fuzz_readers.py runs longer campaigns."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import synthetic_logs as syn
from shared_data import DATA

pytest.importorskip("pyulog")
pytest.importorskip("pymavlink")

MEMORY_BYTES = 2 << 30
TIMEOUT_S = 20.0
WORKER = Path(__file__).with_name("log_mutations.py")
#: one small shared log per format (the suite's budget: the reads are cheap, the imports are not)
SHARED = ("px4/sample_px4_events.ulg", "ardupilot_cutprop/hover_25mm_cut_1.BIN")


def read_mutations(tmp_path, logs) -> list[dict]:
    spec = {"memory_bytes": MEMORY_BYTES, "timeout_s": TIMEOUT_S, "workdir": str(tmp_path), "logs": logs}
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps(spec))
    src = Path(__file__).resolve().parents[1] / "src"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(src), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, str(WORKER), str(spec_path)], capture_output=True, text=True,
                          env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]


def check(records, expected):
    assert len(records) == expected
    bad = [r for r in records if r["outcome"] not in ("result", "error")]
    assert not bad, "\n".join(f"{r['log']} {r['mutation']}: {r['outcome']} {r['message']}" for r in bad[:10])
    for r in records:
        if r["outcome"] == "error":
            assert r["message"] and "\n" not in r["message"], r
    return {o: sum(r["outcome"] == o for r in records) for o in ("result", "error")}


def test_mutated_synthetic_logs(tmp_path):
    logs = [syn.write_ulog(tmp_path / "s.ulg"), syn.write_dataflash(tmp_path / "s.bin"),
            syn.write_tlog(tmp_path / "s.tlog", setpoint=True)]
    spec = [{"path": str(p), "seed": i, "truncations": 30, "flips": 60} for i, p in enumerate(logs)]
    counts = check(read_mutations(tmp_path, spec), 270)
    assert counts["result"] > 0 and counts["error"] > 0  # both kinds happen: the mutations bite


@pytest.mark.skipif(not all((DATA / name).is_file() for name in SHARED), reason="../shared/data is absent")
def test_mutated_shared_logs(tmp_path):
    spec = [{"path": str(DATA / name), "seed": 10 + i, "truncations": 15, "flips": 30} for i, name in enumerate(SHARED)]
    check(read_mutations(tmp_path, spec), 90)
