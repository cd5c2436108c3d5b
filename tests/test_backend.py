"""The library never changes the matplotlib backend a user has chosen; the command line picks Agg."""

import subprocess
import sys
from pathlib import Path

SRC = str(Path(__file__).resolve().parents[1] / "src")


def test_importing_and_plotting_keeps_the_users_backend():
    code = ("import matplotlib; matplotlib.use('svg')\n"
            "import quadfdd.report.charts, quadfdd.report.rig_charts, quadfdd.report.flight_charts\n"
            "print(matplotlib.get_backend())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": SRC, "PATH": ""})
    assert out.stdout.strip() == "svg"
