"""The TEP reader on generated files, and the PCA monitor on the real Braatz data when present."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from quadfdd.cli import main
from quadfdd.core.errors import QuadfddError
from quadfdd.data.tep_data import FAULT_ONSET, load_tep, read_tep_file, variable_names
from quadfdd.monitoring import PCAMonitor, evaluate_tep
from result_schema import valid

TEP_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "tep"
needs_tep = pytest.mark.skipif(not (TEP_DIR / "d00.dat").is_file(),
                               reason="shared TEP data (../shared/data/tep) is absent")


@pytest.fixture
def fake_tep(tmp_path):
    """A folder in the Braatz layout with random data: d00.dat transposed, two test files."""
    rng = np.random.default_rng(0)
    train = rng.standard_normal((500, 52)) @ rng.standard_normal((52, 52)) + 10
    np.savetxt(tmp_path / "d00.dat", train.T)
    for fault in (0, 3):
        test = rng.standard_normal((960, 52)) @ rng.standard_normal((52, 52)) + 10
        np.savetxt(tmp_path / f"d{fault:02d}_te.dat", test)
    return tmp_path, train


def test_reader_transposes_the_training_file(fake_tep):
    folder, train = fake_tep
    data = load_tep(folder)
    assert data.train.shape == (500, 52) and data.onset == FAULT_ONSET
    np.testing.assert_allclose(data.train.to_numpy(), train, rtol=1e-15)
    assert sorted(data.test) == [0, 3] and data.test[3].shape == (960, 52)
    assert list(data.train.columns) == variable_names()
    assert variable_names()[40] == "XMEAS(41)" and variable_names()[51] == "XMV(11)"


def test_reader_errors(fake_tep, tmp_path_factory):
    folder, _ = fake_tep
    with pytest.raises(QuadfddError, match="lacks the test file"):
        load_tep(folder, faults=[1])
    with pytest.raises(QuadfddError, match="unknown TEP fault"):
        load_tep(folder, faults=[22])
    empty = tmp_path_factory.mktemp("empty")
    with pytest.raises(QuadfddError, match="no d00.dat"):
        load_tep(empty)
    with pytest.raises(QuadfddError, match="does not exist"):
        load_tep(empty / "nowhere")
    bad = empty / "d01_te.dat"
    bad.write_text("1 2 3\n4 5 6\n")
    with pytest.raises(QuadfddError, match="expected samples × 52"):
        read_tep_file(bad)
    bad.write_text("1 2 x\n")
    with pytest.raises(QuadfddError, match="cannot read"):
        read_tep_file(bad)


def test_evaluation_rates_are_alarm_shares_before_and_after_onset(fake_tep):
    folder, _ = fake_tep
    result = evaluate_tep(folder, n_components=5)
    alarms = result.monitor.alarms(load_tep(folder).test[3])
    frame = result.to_frame()
    assert frame.loc[3, "spe_detection"] == pytest.approx(alarms.spe.iloc[160:].mean())
    assert frame.loc[3, "t2_false_alarm"] == pytest.approx(alarms.t2.iloc[:160].mean())
    assert frame.loc[0, "name"] == "normal" and frame.loc[3, "name"] == "IDV(3)"
    assert json.loads(json.dumps(result.to_dict()))["n_components"] == 5


def test_cli_reports_a_missing_folder_cleanly(tmp_path):
    result = CliRunner().invoke(main, ["tep", str(tmp_path / "nowhere")])
    assert result.exit_code == 2
    assert "TEP data folder" in result.output and "Traceback" not in result.output


@needs_tep
def test_limits_on_the_braatz_data_match_the_published_values():
    data = load_tep(TEP_DIR, faults=[0])
    monitor = PCAMonitor(n_components=11, alpha=0.99).fit(data.train)
    assert monitor.n_features_in_ == 52 and monitor.n_samples_fit_ == 500
    assert monitor.t2_limit_ == pytest.approx(25.69, abs=0.01)
    assert monitor.spe_limit_ == pytest.approx(41.69, abs=0.01)


@needs_tep
def test_idv1_is_detected_and_idv4_points_to_the_reactor_cooling_water():
    data = load_tep(TEP_DIR, faults=[1, 4])
    result = evaluate_tep(data, n_components=11)
    frame = result.to_frame()
    assert frame.loc[1, "t2_detection"] >= 0.99
    assert frame.loc[1, "spe_detection"] >= 0.99
    after = data.test[4].iloc[data.onset:]
    for method in ("paper", "complete", "rbc"):
        contributions = result.monitor.contributions(after, "spe", method).abs().mean()
        assert contributions.idxmax() == "XMV(10)", method


@needs_tep
def test_cli_prints_every_fault(tmp_path):
    result = CliRunner().invoke(main, ["tep", str(TEP_DIR), "--json"])
    assert result.exit_code == 0, result.output
    report = valid(result.output)["results"]
    assert [row["fault"] for row in report["faults"]] == list(range(22))
    assert report["t2_limit"] == pytest.approx(25.69, abs=0.01)
    text = CliRunner().invoke(main, ["tep", str(TEP_DIR), "-k", "11"])
    assert "IDV(21)" in text.output and "41.69" in text.output


def test_a_test_file_shorter_than_the_onset_is_refused(fake_tep):
    folder, _ = fake_tep
    full = np.loadtxt(folder / "d03_te.dat")
    np.savetxt(folder / "d03_te.dat", full[:FAULT_ONSET])  # healthy part only: no sample after the onset
    with pytest.raises(QuadfddError, match=r"d03_te \(160 samples\) end before the fault onset at sample 160"):
        evaluate_tep(folder, n_components=5)
    result = CliRunner().invoke(main, ["tep", str(folder), "-k", "5"])
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert result.output.startswith("Error: ") and result.output.count("\n") == 1, result.output


def test_tep_names_the_variable_that_carries_the_spe_alarms(tmp_path):
    """A bias put on one variable after the onset: that variable leads the SPE contributions."""
    rng = np.random.default_rng(1)
    mixing = rng.standard_normal((52, 52))
    np.savetxt(tmp_path / "d00.dat", (rng.standard_normal((500, 52)) @ mixing + 10).T)
    test = rng.standard_normal((960, 52)) @ mixing + 10
    column = variable_names().index("XMV(10)")
    test[FAULT_ONSET:, column] += 40 * test[:, column].std()
    np.savetxt(tmp_path / "d04_te.dat", test)
    result = CliRunner().invoke(main, ["tep", str(tmp_path), "-k", "5", "--json"])
    assert result.exit_code == 0, result.output
    assert valid(result.output)["results"]["faults"][0]["top_spe_contribution"] == "XMV(10)"
    text = CliRunner().invoke(main, ["tep", str(tmp_path), "-k", "5"]).output
    assert text.splitlines()[2].split()[-1] == "XMV(10)" and "top SPE contribution" in text


def test_a_missing_tep_folder_or_file_is_a_usage_error(tmp_path):
    for folder in (tmp_path / "nowhere", tmp_path):
        result = CliRunner().invoke(main, ["tep", str(folder)])
        assert result.exit_code == 2 and result.output.startswith("Error: ") and result.output.count("\n") == 1


@needs_tep
def test_idv4_leads_with_the_reactor_cooling_water_flow():
    """The README's claim: XMV(10) has the largest SPE contribution under IDV(4)."""
    result = CliRunner().invoke(main, ["tep", str(TEP_DIR), "--json"])
    rows = {row["fault"]: row for row in valid(result.output)["results"]["faults"]}
    assert rows[4]["top_spe_contribution"] == "XMV(10)"
