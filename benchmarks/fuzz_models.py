"""Fuzz the model and dataset readers with hypothesis, for long runs outside CI.

Each example mutates a fitted model file (byte flips, truncation, spliced garbage) or writes a small
random CSV, then loads it. Anything but a QuadfddError or a correct result is a finding: hypothesis
shrinks it and prints the smallest mutation. Run under a memory limit so that an amplification bug
fails fast instead of swapping:

    PYTHONPATH=src python3 benchmarks/fuzz_models.py [--examples 5000] [--memory-gb 3]
"""

from __future__ import annotations

import argparse
import resource
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadfdd.core.errors import QuadfddError
from quadfdd.core.persist import load_bundle
from quadfdd.data.dataset import read_frame
from quadfdd.fdd.run_window import RunWindow
from quadfdd.plant.experiment import make_dataset
from quadfdd.runs.pipeline import DoubleGranularityFDD


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=2000)
    parser.add_argument("--memory-gb", type=float, default=3.0)
    args = parser.parse_args()
    limit = int(args.memory_gb * 2**30)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    folder = Path(tempfile.mkdtemp(prefix="quadfdd-fuzz-"))
    model = DoubleGranularityFDD(window=RunWindow(decimate=10)).fit(make_dataset(4, [], 0, samples=600, seed=1, log_rate=500)).save(folder / "m.zip")
    original = model.read_bytes()
    reference = load_bundle(model, "double-granularity-fdd")
    mutant = folder / "mutant.zip"
    config = settings(max_examples=args.examples, deadline=None, database=None,
                      suppress_health_check=list(HealthCheck))

    @config
    @given(st.lists(st.tuples(st.integers(0, len(original) - 1), st.integers(1, 255)), max_size=8),
           st.integers(0, len(original)), st.binary(max_size=64))
    def fuzz_model(flips, cut, splice):
        raw = bytearray(original[:cut] + splice + original[cut + len(splice):])
        for at, xor in flips:
            if at < len(raw):
                raw[at] ^= xor
        mutant.write_bytes(bytes(raw))
        try:
            DoubleGranularityFDD.load(mutant)
        except QuadfddError as exc:
            assert "\n" not in str(exc)
            return
        meta, arrays = load_bundle(mutant, "double-granularity-fdd")
        assert meta == reference[0] and arrays.keys() == reference[1].keys()
        assert all((arrays[k] == reference[1][k]).all() for k in arrays), "a damaged file loaded as another model"

    @config
    @given(st.text(max_size=400))
    def fuzz_csv(text):
        path = folder / "d.csv"
        path.write_text(text)
        try:
            frame = read_frame(path)
            DoubleGranularityFDD().fit(frame)
        except QuadfddError:
            pass

    for target in (fuzz_model, fuzz_csv):
        target()
        print(f"{target.__name__}: {args.examples} examples, no finding")


if __name__ == "__main__":
    main()
