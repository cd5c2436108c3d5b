"""The Quanser rig: the reader, the identification and the validation against the measured rig.

The identification test needs no shared data (the simulator's constants are the truth); the
reader and the real-data checks skip cleanly without ../shared/data/quanser_hover.
"""

from __future__ import annotations

import numpy as np
import pytest

from result_schema import valid
from shared_data import DATA

RIG = DATA / "quanser_hover"
needs_rig = pytest.mark.skipif(not RIG.is_dir(), reason="../shared/data/quanser_hover is absent")


def _square(t, period, amp, delay):
    return np.where(((t - delay) // (period / 2)) % 2 == 0, -amp, amp)


def _rig_like_reference(t):
    """±5° yaw and ±4° pitch / roll square waves, switching like the measured record."""
    return np.deg2rad([_square(t, 25, 5, 12.5), _square(t, 12.5, 4, 6.25), _square(t, 10, 4, 5.0)])


def test_lag_matches_the_analytic_first_order_step_response():
    from quadfdd.vehicle.motor import first_order_lag

    dt, tau = 0.002, 0.05
    v = np.zeros((200, 1))
    v[1:] = 1.0  # the drive steps to 1 V after the first sample
    t = np.arange(200) * dt
    expected = np.where(t > dt / 2, 1 - np.exp(-(t - dt) / tau), 0.0)
    np.testing.assert_allclose(first_order_lag(v, dt, tau)[0][:, 0], np.clip(expected, 0, None), atol=1e-12)
    np.testing.assert_array_equal(first_order_lag(v, dt, 0.0)[0], v)


@pytest.mark.slow  # long end to end: run by CI (python -m pytest -m slow)
def test_identification_recovers_the_simulators_constants_within_its_intervals():
    from quadfdd.model.identify import identify, prior_gains
    from quadfdd.plant.simulate import simulate
    from quadfdd.vehicle.params import HoverParams

    p = HoverParams()
    frame = simulate(1, samples=5001, log_rate=500, reference=_rig_like_reference, seed=1, params=p).to_frame()
    ide = identify(frame, horizon_s=0.5)
    truth = np.r_[prior_gains(p), p.tau_m]  # independent: Kt,c/Jzz, Kf l/Jyy, Kf l/Jxx from Table 5
    np.testing.assert_allclose(truth, [0.0036 / 0.110, 0.1188 * 0.197 / 0.0552, 0.1188 * 0.197 / 0.0552, 0.05])
    lo, hi = ide.ci95[:4].T
    assert np.all((lo <= truth) & (truth <= hi)), (ide.values[:4], ide.ci95[:4])
    np.testing.assert_allclose(ide.values[:4], truth, rtol=0.05)
    # the intervals are informative, not just wide
    assert np.all((hi - lo) / truth < 0.5)


def test_identification_refuses_a_horizon_no_run_covers():
    from quadfdd.core.errors import QuadfddError
    from quadfdd.model.identify import identify
    from quadfdd.plant.simulate import simulate

    frame = simulate(1, samples=50, log_rate=500, seed=0).to_frame()
    with pytest.raises(QuadfddError, match="long enough"):
        identify(frame, horizon_s=0.5)


def test_reader_names_a_missing_folder(tmp_path):
    from quadfdd.core.errors import QuadfddError
    from quadfdd.logs.quanser import read_quanser_hover

    with pytest.raises(QuadfddError, match="no such folder"):
        read_quanser_hover(tmp_path / "nowhere")
    with pytest.raises(QuadfddError, match="sample_data_yaw.mat"):
        read_quanser_hover(tmp_path)


@pytest.fixture(scope="module")
def rig_frame():
    if not RIG.is_dir():
        pytest.skip("../shared/data/quanser_hover is absent")
    from quadfdd.logs.quanser import read_quanser_hover

    return read_quanser_hover(RIG)


@needs_rig
def test_reader_gives_the_schema_in_rad_on_the_encoder_grid(rig_frame):
    from scipy.io import loadmat

    from quadfdd.core import schema
    from quadfdd.rig.noise import quantisation

    assert len(rig_frame) == 9896
    assert set(schema.ANGLES + schema.EULER_RATES + schema.voltages() + schema.REFS) <= set(rig_frame.columns)
    np.testing.assert_allclose(np.diff(rig_frame["t"]), 0.002)
    raw_pitch = loadmat(RIG / "sample_data_pitch.mat")["data_pitch"][:, 2]
    np.testing.assert_allclose(rig_frame["phi"], np.deg2rad(raw_pitch))  # front/back axis = the project's roll
    raw_right = loadmat(RIG / "sample_data_Vr.mat")["data_Vr"][:, 1]
    np.testing.assert_allclose(rig_frame["V2"], raw_right)
    assert quantisation(rig_frame)["on_grid_share"] == 1.0
    v = rig_frame[schema.voltages()].to_numpy()
    assert v.min() >= 0 and v.max() <= 24


@needs_rig
def test_the_mapping_has_the_prior_models_signs(rig_frame):
    """Each measured angle's acceleration regressed on the voltages carries B's sign pattern."""
    from scipy.signal import savgol_filter

    from quadfdd.core import schema
    from quadfdd.model.identify import sign_pattern

    v = rig_frame[schema.voltages()].to_numpy()
    s = sign_pattern()
    for k, a in enumerate(schema.ANGLES):
        acc = savgol_filter(rig_frame[a].to_numpy(), 41, 3, deriv=2, delta=0.002)
        coef = np.linalg.lstsq(np.column_stack([v @ s[k], np.ones(len(v))]), acc, rcond=None)[0][0]
        assert coef > 0, a


@pytest.fixture(scope="module")
def study(rig_frame):
    from quadfdd.rig.study import run_study

    return run_study(rig_frame)


@needs_rig
@pytest.mark.slow  # long end to end: run by CI (python -m pytest -m slow)
def test_identified_parameters_predict_the_rig_better_than_table5(study):
    rows = {(r["model"], r["params"], r["horizon_s"]): r for r in study["free_run"]}
    for h in (0.5, 2.0):
        for model in ("prior", "hybrid", "full"):
            for a in ("psi", "theta", "phi"):
                assert rows[(model, "measured", h)][a] < rows[(model, "table5", h)][a], (model, h, a)
    # the stand's restoring moment is what keeps a model near the rig over 2 s: the rig-matched full model
    # (measured parameters, restoring stiffness and offset) within 2 deg on every axis, the identified
    # output-error model without it far off
    for a in ("psi", "theta", "phi"):
        assert rows[("full", "measured", 2.0)][a] < 2.0, a
        assert rows[("full", "measured", 2.0)][a] < rows[("OE", "measured", 2.0)][a], a
    assert study_match(study)["within_goal"]


def study_match(study):
    from quadfdd.rig.study import rig_match

    return rig_match(study)


@needs_rig
@pytest.mark.slow  # long end to end: run by CI (python -m pytest -m slow)
def test_the_lqr_loop_on_the_rig_matched_plant_is_stable(study):
    loops = {r["params"]: r for r in study["closed_loop"]}
    assert loops["measured"]["max_real_pole"] < 0
    # the simulated loop on the measured plant tracks the rig's references: bounded, within a few degrees
    assert max(loops["measured"][a] for a in ("psi", "theta", "phi")) < 2.0


@needs_rig
@pytest.mark.slow  # long end to end: run by CI (python -m pytest -m slow)
def test_measured_preset_is_what_the_identification_gives(study):
    from quadfdd.vehicle.params import PARAM_PRESETS, quanser_hover_measured

    preset, fresh = quanser_hover_measured(), study["params"]["measured"]
    assert PARAM_PRESETS["measured"] is quanser_hover_measured
    for name in ("kf", "kq", "tau_m", "v_base"):
        assert getattr(preset, name) == pytest.approx(getattr(fresh, name), rel=0.02), name
    np.testing.assert_allclose(preset.airframe.inertia, fresh.airframe.inertia, rtol=0.02)
    np.testing.assert_allclose(preset.restoring_stiffness, fresh.restoring_stiffness, rtol=0.02)
    np.testing.assert_allclose(preset.restoring_offset, fresh.restoring_offset, atol=1e-3)


def test_simulate_accepts_the_measured_preset(tmp_path):
    from click.testing import CliRunner

    from quadfdd.cli import main

    out = tmp_path / "d.csv"
    import pandas as pd

    from quadfdd.core import schema
    from quadfdd.vehicle.params import HoverParams, quanser_hover_measured

    res = CliRunner().invoke(main, ["simulate", "--healthy-runs", "1", "--runs", "0", "--samples", "5",
                                    "--params", "measured", "--out", str(out)])
    assert res.exit_code == 0, res.output
    frame = pd.read_csv(out)
    # the rotors start at the steady speed of the preset's base voltage, k_omega * v_base: the measured
    # rig's 2.84 V, not Table 5's 3.5 V
    measured, table5 = quanser_hover_measured(), HoverParams()
    omega0 = frame[[f"{c}_true" for c in schema.rotor_speeds()]].to_numpy()[0]
    np.testing.assert_allclose(omega0, measured.k_omega * measured.v_base, rtol=1e-9)
    assert not np.allclose(omega0, table5.k_omega * table5.v_base, rtol=0.05)
    assert len(frame) == 5


@needs_rig
def test_rig_command_writes_the_report(tmp_path):

    from click.testing import CliRunner

    from quadfdd.cli import main

    res = CliRunner().invoke(main, ["rig", str(RIG), "--report", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    for name in ("index.html", "rig.json", "noise.png", "closed_loop.png", "free_run_2s.png"):
        assert (tmp_path / name).is_file(), name
    from quadfdd.report.check import check_page, render_problems

    assert check_page(tmp_path / "index.html") == []
    assert render_problems(tmp_path / "index.html") in (None, [])  # None: no headless Chromium here
    summary = valid(tmp_path / "rig.json")["results"]
    assert valid(res.stdout)["results"]["identification"] == summary["identification"]
    assert {r["parameter"] for r in summary["identification"]} >= {"Kt,c/Jzz", "Kf*l/Jxx", "Kf*l/Jyy", "tau_m"}


def test_the_record_is_cut_into_training_and_held_out_runs():
    import pandas as pd

    from quadfdd.core import schema
    from quadfdd.rig.healthy import split, with_rotor_speeds
    from quadfdd.vehicle.params import quanser_hover_measured

    t = np.arange(0, 10.0, 0.002)
    frame = pd.DataFrame({schema.RUN: 0, schema.TIME: t, **{v: 2.8 + 0.1 * np.sin(t) for v in schema.voltages()}})
    train, test = split(frame, share=0.6, run_s=2.0)
    assert train[schema.RUN].nunique() == 3 and test[schema.RUN].nunique() == 2
    assert train[schema.TIME].max() < 2.0 and set(train[schema.RUN]).isdisjoint(set(test[schema.RUN]))
    assert len(train) + len(test) == len(frame)
    p = quanser_hover_measured()
    omega = with_rotor_speeds(frame, p)[schema.rotor_speeds()].to_numpy()
    # the motor lag's steady state: k_omega times the (slowly varying) voltage, after a few time constants
    np.testing.assert_allclose(omega[-1], p.k_omega * frame[schema.voltages()].to_numpy()[-1], rtol=1e-2)


@needs_rig
@pytest.mark.slow  # long end to end: run by CI (python -m pytest -m slow)
def test_the_healthy_rig_record_scored_with_both_secondary_variables(study):
    rows = {r["secondary"]: r for r in study["healthy"]}
    assert set(rows) == {"hybrid", "physics"}
    physics = rows["physics"]
    assert physics["calibration"] == "calibrated" and 0 <= physics["runs alarmed"] <= physics["held-out runs"]
