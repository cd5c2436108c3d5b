"""`quadfdd log` imports only what it uses: reading, fitting and scoring logs imports neither scipy.signal
(its filters run as lfilter's arithmetic, `vehicle.motor.linear_filter`), nor scipy.optimize (the
calibration's Gumbel fit finds its root by `ar_simulation.brent_root`), nor, for a DataFlash log,
pymavlink (parsed with numpy, `logs.dataflash_frames`), nor the optional packages for reports and fleets.
Run in a fresh process: the test session has imported everything already."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import flight_sim as fs
from shared_data import DATA

pytest.importorskip("pyulog")

ROOT = Path(__file__).resolve().parents[1]
#: modules `quadfdd log` has no use for on these logs
UNUSED = ("scipy.signal", "scipy.optimize", "pymavlink", "matplotlib", "dask", "pyarrow.parquet")
CUT = DATA / "ardupilot_cutprop"


def imported_by_log(args) -> list[str]:
    """Which of `UNUSED` a process running ``quadfdd log ARGS`` imported (it must score them: exit 0)."""
    code = ("import json, runpy, sys\n"
            f"sys.argv = ['quadfdd', 'log', *{list(map(str, args))!r}]\n"
            "try:\n    runpy.run_module('quadfdd', run_name='__main__')\n"
            "except SystemExit as exc:\n    assert not exc.code, exc.code\n"
            f"print(json.dumps([m for m in {UNUSED!r} if m in sys.modules]))\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_scoring_ulogs_imports_no_scipy_signal(tmp_path):
    good = [fs.write_hover_ulog(tmp_path / f"good{k}.ulg", 70 + k) for k in range(2)]
    faulty = fs.write_hover_ulog(tmp_path / "faulty.ulg", 72, fault_at=30.0)
    assert imported_by_log(["--train", good[0], "--train", good[1], faulty]) == []


@pytest.mark.skipif(not CUT.is_dir(), reason="../shared/data is absent")
def test_scoring_dataflash_logs_imports_neither_scipy_signal_nor_pymavlink():
    args = ["--train", CUT / "hover_good_prop_1.BIN", "--train", CUT / "hover_good_prop_2.BIN",
            CUT / "hover_25mm_cut_1.BIN"]
    assert imported_by_log(args) == []
