"""Model files saved by quadfdd 0.1.0 (layout 1, before every part was nested by `persist.nest`).

The files under ``tests/data/layout1`` were written by that version: the PCA monitor's layout did not
change and loads as it was fitted; the others are refused in one line that names the version that
wrote them and the command that makes a new one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from quadfdd.core.errors import QuadfddError
from quadfdd.flight.model import FlightFDD
from quadfdd.model.hybrid.hybrid_model import HybridModel
from quadfdd.monitoring import PCAMonitor
from quadfdd.runs.pipeline import DoubleGranularityFDD

OLD = Path(__file__).parent / "data" / "layout1"


def test_an_old_pca_monitor_loads_as_it_was_fitted():
    # how the file was made: PCAMonitor(2).fit(x) on these samples
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 3))
    x[:, 2] += x[:, 0]
    old, refit = PCAMonitor.load(OLD / "pca.zip"), PCAMonitor(2).fit(x)
    np.testing.assert_allclose(old.t2(x), refit.t2(x), rtol=1e-12)
    np.testing.assert_allclose(old.spe(x), refit.spe(x), rtol=1e-12, atol=1e-15)
    assert (old.t2_limit_, old.spe_limit_) == pytest.approx((refit.t2_limit_, refit.spe_limit_), rel=1e-12)


@pytest.mark.parametrize("cls, name, remedy", [
    (DoubleGranularityFDD, "fdd.zip", "refit it with 'quadfdd fit'"),
    (DoubleGranularityFDD, "fdd_hybrid.zip", "refit it with 'quadfdd fit'"),
    (FlightFDD, "flight.zip", "refit it with 'quadfdd log --train HEALTHY --save MODEL'"),
    (HybridModel, "hybrid.zip", "fit it again"),
])
def test_an_older_layout_is_refused_with_how_to_refit(cls, name, remedy):
    with pytest.raises(QuadfddError) as info:
        cls.load(OLD / name)
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(OLD / name))
    assert "older layout 1 (saved by quadfdd 0.1.0), which this quadfdd no longer reads; " + remedy in message


def test_a_new_file_round_trips_its_layout(tmp_path):
    from quadfdd.core.persist import KIND_VERSIONS, load_bundle

    rng = np.random.default_rng(1)
    path = PCAMonitor(2).fit(rng.normal(size=(40, 3))).save(tmp_path / "m.zip")
    assert load_bundle(path, "pca-monitor")[0]["kind_version"] == KIND_VERSIONS["pca-monitor"][0]


@pytest.mark.parametrize("args, remedy", [
    # the data: a dataset's name (diagnose refuses a DATA that is no dataset before loading the model)
    (["diagnose", OLD / "fdd.zip", OLD / "data.csv"], "refit it with 'quadfdd fit'"),
    (["log", OLD / "pca.zip", "--model", OLD / "flight.zip"], "refit it with 'quadfdd log --train HEALTHY --save MODEL'"),
])
def test_the_commands_refuse_an_old_model_in_one_line(args, remedy):
    from click.testing import CliRunner

    from quadfdd.cli import main

    out = CliRunner().invoke(main, [str(a) for a in args])
    assert out.exit_code == 1 and out.stdout == "" and "Traceback" not in out.output, out.output
    assert out.stderr.startswith("Error: ") and out.stderr.count("\n") == 1 and out.stderr.rstrip().endswith(remedy)
