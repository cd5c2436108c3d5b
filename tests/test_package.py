"""The front door: `from quadfdd import ...` gives the defining modules' objects, loaded only when asked."""

from __future__ import annotations

import importlib
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import quadfdd

FRONT_DOOR = ("DoubleGranularityFDD", "FlightFDD", "LiveMonitor", "PCAMonitor", "read_log", "simulate",
              "make_dataset")
#: what `import quadfdd` must not load (the command line starts from the package)
HEAVY = ("numpy", "pandas", "scipy", "sklearn", "numba", "matplotlib", "quadfdd.fdd", "quadfdd.runs", "quadfdd.flight", "quadfdd.plant",
         "quadfdd.logs", "quadfdd.mavlink", "quadfdd.data", "quadfdd.monitoring", "quadfdd.model", "quadfdd.vehicle")


def _loaded_after(code: str) -> list[str]:
    """Modules in sys.modules after running `code` in a fresh interpreter."""
    out = subprocess.run([sys.executable, "-c", f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.splitlines()[-1])


def test_the_front_door_names_are_the_defining_modules_objects():
    from quadfdd import DoubleGranularityFDD, FlightFDD, LiveMonitor, PCAMonitor, make_dataset, read_log, simulate

    found = dict(zip(FRONT_DOOR, (DoubleGranularityFDD, FlightFDD, LiveMonitor, PCAMonitor, read_log, simulate,
                                  make_dataset)))
    for name, value in found.items():
        home = importlib.import_module(value.__module__)
        assert getattr(home, name) is value
        assert home.__name__ != "quadfdd"  # defined where it lives, not copied here
    assert set(FRONT_DOOR) <= set(quadfdd.__all__) <= set(FRONT_DOOR) | {"__version__"}
    assert set(FRONT_DOOR) <= set(dir(quadfdd))


def test_import_quadfdd_loads_nothing_heavy():
    loaded = set(_loaded_after("import quadfdd"))
    assert "quadfdd" in loaded
    assert [m for m in HEAVY if m in loaded] == []


def test_a_name_is_loaded_on_first_use_only():
    loaded = set(_loaded_after("import quadfdd\nquadfdd.PCAMonitor"))
    assert {"quadfdd.monitoring.pca", "numpy"} <= loaded  # the check above would see a heavy import
    assert "quadfdd.flight.model" not in loaded


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'FDD'"):
        quadfdd.FDD  # noqa: B018
    with pytest.raises(ImportError):
        exec("from quadfdd import FDD", {})


def test_the_readmes_python_imports_work():
    """Each import line of the README's Python examples runs."""
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    lines = [line for block in blocks for line in block.splitlines() if line.startswith(("from quadfdd", "import quadfdd"))]
    assert lines  # the README shows the API
    for line in lines:
        exec(line, {})


def test_every_commands_help_loads_no_numpy_pandas_scipy_or_matplotlib():
    """``quadfdd --help`` and each command's ``--help``, one after the other in one fresh interpreter: the
    modules they load together hold none of the heavy ones (a help shows text; it imports no library)."""
    code = ("import contextlib, io\nfrom quadfdd.cli import main\n"
            "for args in [[]] + [[name] for name in sorted(main.commands)]:\n"
            "    with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
            "        main([*args, '--help'])")
    loaded = set(_loaded_after(code))
    assert "quadfdd.cli.flight" in loaded  # the commands' modules were loaded
    assert [m for m in ("numpy", "pandas", "scipy", "matplotlib", "numba") if m in loaded] == []
