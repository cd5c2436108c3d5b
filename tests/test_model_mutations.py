"""A seeded, bounded mutation campaign against model files: truncations, byte flips and edited values.

Every mutant is loaded in a child process under a memory limit. Each must give a clear one-line
QuadfddError or load as a model; a model loaded from a truncated or byte-flipped file must hold
exactly the original's data (anything else would be a silent misdiagnosis), and every edit that
puts a non-finite number where fit never does must be refused.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadfdd.fdd.run_window import RunWindow
from quadfdd.plant.experiment import make_dataset
from quadfdd.runs.pipeline import DoubleGranularityFDD
from test_damaged_models import EDITS, edited, parts, write

SEED, N_TRUNCATIONS, N_FLIPS, N_VALUE_EDITS = 13, 50, 100, 40
MEMORY_LIMIT = 3 << 30  # bytes of address space for the child: a decompression bomb dies, a model loads

WORKER = r"""
import json, resource, sys, traceback
resource.setrlimit(resource.RLIMIT_AS, (int(sys.argv[3]), int(sys.argv[3])))
import numpy as np
from quadfdd.runs.pipeline import DoubleGranularityFDD
from quadfdd.core.errors import QuadfddError
from quadfdd.core.persist import load_bundle

def content(path):
    meta, arrays = load_bundle(path, "double-granularity-fdd")
    return meta, {k: v.tobytes() + str(v.dtype).encode() + str(v.shape).encode() for k, v in arrays.items()}

original = content(sys.argv[1])
for line in open(sys.argv[2]):
    path = line.strip()
    try:
        DoubleGranularityFDD.load(path)
        row = {"path": path, "outcome": "model", "same": content(path) == original}
    except QuadfddError as exc:
        row = {"path": path, "outcome": "error", "message": str(exc)}
    except BaseException as exc:
        row = {"path": path, "outcome": "traceback", "message": "".join(traceback.format_exception(exc))[-2000:]}
    print(json.dumps(row), flush=True)
"""


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    train = make_dataset(4, [], 0, samples=600, seed=1, log_rate=500)
    return DoubleGranularityFDD(window=RunWindow(decimate=10)).fit(train).save(tmp_path_factory.mktemp("model") / "model.zip")


def numeric_leaves(node, path=()):
    """Paths of every number in a JSON document."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from numeric_leaves(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from numeric_leaves(v, (*path, i))
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        yield path


def mutants(model: Path, folder: Path) -> dict[str, str]:
    """Write the mutants; returns {path: family}."""
    rng = np.random.default_rng(SEED)
    data = model.read_bytes()
    out = {}
    for k, n in enumerate(sorted(rng.choice(len(data), N_TRUNCATIONS, replace=False))):
        (folder / f"trunc{k}.zip").write_bytes(data[:n])
        out[str(folder / f"trunc{k}.zip")] = "truncation"
    for k in range(N_FLIPS):
        raw = bytearray(data)
        raw[rng.integers(len(raw))] ^= int(rng.integers(1, 256))
        (folder / f"flip{k}.zip").write_bytes(bytes(raw))
        out[str(folder / f"flip{k}.zip")] = "flip"
    meta, arrays = parts(model)
    for name, edit in EDITS.items():
        m, a = edited(meta, arrays, edit)
        path = write(folder / f"edit_{name.replace(' ', '_')}.zip", json.dumps(m).encode(), a)
        out[str(path)] = "edit"
    # random non-finite numbers where fit only ever writes finite ones
    leaves = [p for p in numeric_leaves(meta) if "quadfdd_version" not in p and p[:1] != ("format_version",)]
    keys = sorted(arrays)
    for k in range(N_VALUE_EDITS):
        m, a = json.loads(json.dumps(meta)), {key: v.copy() for key, v in arrays.items()}
        bad = [float("nan"), float("inf"), -float("inf")][k % 3]
        if k % 2:
            key = keys[rng.integers(len(keys))]
            if not np.issubdtype(a[key].dtype, np.floating) or a[key].size == 0:
                continue
            a[key].flat[rng.integers(a[key].size)] = bad
        else:
            *head, last = leaves[rng.integers(len(leaves))]
            node = m
            for step in head:
                node = node[step]
            node[last] = bad
        path = write(folder / f"value{k}.zip", json.dumps(m).encode(), a)
        out[str(path)] = "edit"
    return out


def test_mutated_models_give_an_error_or_the_original(model, tmp_path):
    family = mutants(model, tmp_path)
    listing = tmp_path / "mutants.txt"
    listing.write_text("\n".join(family) + "\n")
    src = Path(__file__).resolve().parents[1] / "src"
    env = {**os.environ, "PYTHONPATH": str(src), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, "-c", WORKER, str(model), str(listing), str(MEMORY_LIMIT)],
                          capture_output=True, text=True, env=env, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    assert len(rows) == len(family)
    tracebacks = [r for r in rows if r["outcome"] == "traceback"]
    assert not tracebacks, tracebacks[:3]
    for r in rows:
        if r["outcome"] == "error":
            assert "\n" not in r["message"] and r["message"], r
        elif family[r["path"]] == "edit":
            pytest.fail(f"an edited model loaded: {r['path']}")
        else:
            assert r["same"], f"a damaged file loaded as a different model: {r['path']}"
    assert sum(r["outcome"] == "error" for r in rows) > 0.9 * len(rows)
