"""Bounds: a glob over a symbolic-link loop ends, every command holds to the memory limit (an
allocation past it is one line, not swap), a window as long as a lifetime is refused, a one-row
dataset and a full disk under stdout are one clear line each."""

from __future__ import annotations

import glob
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cli_invoke import one_line, run
from quadfdd.flight.fleet import expand_logs, glob_paths

SRC = Path(__file__).resolve().parents[1] / "src"
ENV = {**os.environ, "PYTHONPATH": str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def tree(root: Path) -> Path:
    for name in ("logs/a.ulg", "logs/sub/b.BIN", "logs/sub/deeper/c.tlog", "logs/sub/n.txt", "logs/.hidden/x.ulg"):
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_bytes(b"")
    return root


@pytest.mark.parametrize("pattern", ["logs/**/*.ulg", "**/*", "logs/**", "**/*.BIN", "logs/*/deeper/*",
                                     "logs/**/deeper/*", "logs/*.ulg", "**"])
def test_the_loop_safe_glob_matches_what_glob_matches(tmp_path, monkeypatch, pattern):
    monkeypatch.chdir(tree(tmp_path))
    assert sorted(glob_paths(pattern)) == sorted(glob.glob(pattern, recursive=True))
    absolute = str(tmp_path / pattern)
    assert sorted(glob_paths(absolute)) == sorted(glob.glob(absolute, recursive=True))


def test_a_glob_over_a_symbolic_link_loop_ends_with_each_log_once(tmp_path):
    root = tree(tmp_path)
    (root / "logs/sub/up").symlink_to("..")  # a folder that holds its parent
    (root / "logs/self").symlink_to(".")
    (root / "logs/sub/deeper/top").symlink_to(root)
    (root / "logs/dangling").symlink_to(root / "nowhere")
    found = expand_logs(str(root / "**" / "*"))
    assert [Path(p).name for p in found] == ["a.ulg", "b.BIN", "c.tlog"]
    out = run("fleet", root / "**" / "*.ulg", "--serial", "--model", root / "none.zip")
    assert out.exit_code == 2 and "does not exist" in out.output  # reached only after the glob ended


HOGS = {"at once": "    return np.ones(int(4e8))\n",  # 3.2 GB in one allocation: the data segment's bound
        "bit by bit": "    import time\n    kept = []\n"  # 100 MB at a time, up to 3 GB: the resident watch
                      "    for _ in range(30):\n        kept.append(np.ones(int(1.25e7)))\n        time.sleep(0.05)\n"}


def memory_hog_code(hog: str, tmp_path: Path) -> str:
    """A fit whose reading allocates 3 GB or more (no estimate foresees it)."""
    return ("import resource, sys\n"
            "import numpy as np\n"
            "from quadfdd.data import dataset\n"
            "def hog(*args, **kwargs):\n"
            + HOGS[hog] +
            "dataset.read_frame = hog\n"
            "from quadfdd.cli import run\n"
            f"sys.argv = ['quadfdd', 'fit', {str(tmp_path / 'd.csv')!r}, '--out', {str(tmp_path / 'm.zip')!r}]\n"
            "try:\n"
            "    run()\n"
            "finally:\n"
            "    sys.stderr.write(f'peak {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}\\n')\n")


@pytest.mark.parametrize("hog", sorted(HOGS))
def test_every_command_holds_to_the_memory_limit(tmp_path, hog):
    (tmp_path / "d.csv").write_text("t\n0\n")
    done = subprocess.run([sys.executable, "-c", memory_hog_code(hog, tmp_path)], capture_output=True, text=True,
                          timeout=300, env={**ENV, "QUADFDD_MEMORY_LIMIT": "1G"})
    lines = done.stderr.splitlines()
    assert done.returncode == 1, done.stderr
    assert lines[0] == ("Error: the command needed more memory than the limit of 1 GB; raise it with "
                        "QUADFDD_MEMORY_LIMIT (e.g. QUADFDD_MEMORY_LIMIT=16G) if the machine has it, or give it less data")
    assert int(lines[-1].split()[1]) < 1_500_000  # kB: refused at once, or within a look of the watch
    assert not (tmp_path / "m.zip").exists()


def test_a_slow_window_longer_than_the_training_flights_is_refused(tmp_path):
    pytest.importorskip("pyulog")
    import flight_sim as fs

    healthy = fs.write_hover_ulog(tmp_path / "healthy.ulg", 12)
    # an hour: longer than the flights, within the one day every window is held to (`core.estimator.LONGEST_WINDOW_S`)
    one_line(run("log", healthy, "--train", healthy, "--slow-s", "3600"), 1, "slow window", "shorter than the training")
    one_line(run("log", healthy, "--train", healthy, "--slow-s", "1e9"), 1, "slow_s", "86400")


def test_a_one_row_dataset_is_one_line(tmp_path):
    out = run("simulate", "--healthy-runs", "1", "--runs", "0", "--samples", "600", "--out", tmp_path / "h.csv")
    assert out.exit_code == 0, out.output
    assert run("fit", tmp_path / "h.csv", "--out", tmp_path / "m.zip").exit_code == 0
    lines = (tmp_path / "h.csv").read_text().splitlines()
    for n in (1, 2):
        (tmp_path / "short.csv").write_text("\n".join(lines[: n + 1]) + "\n")
        for args in (["fit", tmp_path / "short.csv", "--out", tmp_path / "s.zip"],
                     ["diagnose", tmp_path / "m.zip", tmp_path / "short.csv"]):
            out = run(*args)  # (diagnose says the model's notes first)
            errors = [ln for ln in out.output.splitlines() if ln.startswith("Error:")]
            assert out.exit_code == 1 and errors == out.output.splitlines()[-1:], out.output
            assert "unexpected" not in out.output and "Traceback" not in out.output


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
@pytest.mark.parametrize("args", [["--version"], ["model", "--help"], ["simulate", "--healthy-runs", "1", "--runs", "0",
                                                                       "--samples", "50", "--out", "{tmp}/d.csv"]])
def test_a_full_disk_under_stdout_is_one_line(tmp_path, args):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    with open("/dev/full", "w") as full:
        done = subprocess.run([sys.executable, "-m", "quadfdd", *args], stdout=full, stderr=subprocess.PIPE, text=True,
                              timeout=300, env=ENV)
    assert done.returncode == 1, done.stderr
    assert done.stderr.splitlines() == ["Error: cannot write the output: No space left on device; free some space "
                                        "or write elsewhere"]
