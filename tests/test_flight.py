"""Scoring flight logs with the pipeline (`quadfdd.flight.model`), the pipeline's flight options,
fleet execution and the live monitor."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import flight_sim as fs
from quadfdd.core import schema
from quadfdd.core.errors import NotFittedError, QuadfddError

pytest.importorskip("pyulog")

from quadfdd.flight.log_score import EARLY_ALARM_S, detection_over_limit
from quadfdd.flight.model import FlightFDD, diagnose_log
from quadfdd.flight.prep import HeadingHighPass, angle_inputs, steady_stretches, transform_angles
from quadfdd.logs.read import read_log  # noqa: E402

FAULT_AT = 30.0


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("flight")
    return {"faulty": fs.write_hover_ulog(d / "faulty.ulg", 1, fault_at=FAULT_AT),
            "healthy": fs.write_hover_ulog(d / "healthy.ulg", 2),
            "healthy2": fs.write_hover_ulog(d / "healthy2.ulg", 3)}


@pytest.fixture(scope="module")
def model(logs):
    return FlightFDD().fit([read_log(logs["healthy"])])


def first_persistent(mask, k):
    """Index of the first k consecutive True values, by a plain loop."""
    run = 0
    for i, m in enumerate(mask):
        run = run + 1 if m else 0
        if run == k:
            return i - k + 1
    return None


# ------------------------------------------------------------------------------- the numbers
def test_scores_a_labelled_fault_against_independent_counts(logs):
    s = diagnose_log(logs["faulty"], train_seconds=10.0)
    d = s.diagnosis
    t = np.asarray(d.t)
    st = d.stages["detection"]
    over = (np.asarray(st.t2) > st.t2_limit) | (np.asarray(st.spe) > st.spe_limit)
    pre = t < FAULT_AT - EARLY_ALARM_S     # alarms within 0.5 s before the label count as label timing
    assert s.onset_s == pytest.approx(FAULT_AT)
    assert s.pre_onset_alarm_share == pytest.approx(over[pre].sum() / pre.sum())
    assert s.alarm_rate == pytest.approx(over.sum() / over.size)
    k = first_persistent(over[~pre], FlightFDD().alarm.at_rate(s.rate_hz).persistence)  # 0.1 s, at least 2 samples
    assert s.detected_after_onset and s.delay_s == pytest.approx(t[~pre][k] - FAULT_AT)
    assert -EARLY_ALARM_S <= s.delay_s < 0.5
    # trained on the first 10 s of the segment (it starts 2 s after take-off), scored after them
    assert s.segment["start_s"] == s.scored_from_s == pytest.approx(12.0, abs=0.03)
    # 10 s of training cannot calibrate the budget (inconclusive), unless the vehicle loses control or a motor
    # is pinned at its maximum while it hovers on (the weak motor 1 here: a fault whatever the calibration);
    # the episode at the onset names motor 1
    assert s.status == ("fault" if s.loss_of_control or s.first_rule == "plausibility" else "inconclusive")
    assert 1 in s.components_after_onset
    # the weak motor's command is pinned at 1.0 in the synthetic log: named in the saturation evidence
    assert any(e.startswith("saturation: motor 1") for e in s.evidence) or s.first_alarm_s < FAULT_AT
    assert any("rotor stage is absent" in n for n in s.notes)
    assert "rotor" not in s.stages


def test_a_healthy_model_alarms_more_on_the_faulty_log(logs, model):
    faulty = diagnose_log(logs["faulty"], model)
    healthy = diagnose_log(logs["healthy2"], model)
    assert faulty.alarm_rate > 5 * healthy.alarm_rate
    # labelled healthy throughout: no onset, so no false-alarm rate before it and no delay
    assert healthy.onset_s is None and healthy.pre_onset_alarm_share is None and healthy.delay_s is None
    assert healthy.alarm_rate < 0.1
    assert faulty.pre_onset_alarm_share < 0.1
    assert 1 in faulty.components_after_onset
    assert model.angles_used_ == {"psi": "error", "theta": "error", "phi": "error"}
    assert model.fdd_.fine_used_ == {"motor": "effectiveness"}
    assert model.fdd_.namer.statistic_rule == "isolating" and model.fdd_.variables.fine == "auto"


def test_save_and_load_score_the_same(tmp_path, logs, model):
    path = model.save(tmp_path / "m.zip")
    again = FlightFDD.load(path)
    a, b = diagnose_log(logs["faulty"], model).to_dict(), diagnose_log(logs["faulty"], again).to_dict()
    assert a == b
    assert again.rate_hz_ == model.rate_hz_ and again.airframe_ == model.airframe_


def test_score_dict_is_json_and_row_matches(logs, model):
    import json

    s = diagnose_log(logs["faulty"], model)
    d = json.loads(json.dumps(s.to_dict(diagnosis=True)))
    assert d["delay_s"] == pytest.approx(s.delay_s) and d["diagnosis"]["components"] == s.components
    assert s.row()["motors"] == ",".join(map(str, s.components))


def test_plot_shares_one_time_axis(logs, model):
    score = diagnose_log(logs["faulty"], model)
    fig = score.plot()
    axes = fig.axes
    groups = {v.rstrip("0123456789") for v in score.evidence_series["motor"]}
    assert len(axes) == 1 + len(groups) + 1  # detection; each motor-stage variable against its band; attitude
    assert all(ax.get_shared_x_axes().joined(axes[0], ax) for ax in axes)
    onset_lines = [ln for ln in axes[-1].get_lines() if list(ln.get_xdata()) == [FAULT_AT, FAULT_AT]]
    assert onset_lines


# ---------------------------------------------------------------------------- angle handling
def test_heading_high_pass_decays_as_exp_after_a_step():
    t = np.arange(0, 10, 0.1)
    psi = np.where(t >= 1.0 - 1e-9, 1.0, 0.0)
    out = HeadingHighPass(2.0).apply(t, psi)
    k = np.flatnonzero(t >= 1.0 - 1e-9)
    np.testing.assert_allclose(out[k], np.exp(-(t[k] - t[k[0]] + 0.1) / 2.0), rtol=1e-9)
    np.testing.assert_allclose(out[: k[0]], 0.0)
    f = HeadingHighPass(2.0)  # the online steps are the same recursion
    np.testing.assert_allclose([f.step(a, b) for a, b in zip(t, psi)], out)


def test_angle_inputs_and_transform():
    frame = pd.DataFrame({"t": [0.0, 0.1], "psi": [1.0, 1.2], "theta": [0.1, 0.2], "phi": [0.0, 0.3],
                          "psi_ref": [0.5, 0.5], "theta_ref": [0.1, 0.1], "phi_ref": [0.0, 0.0]})
    used = angle_inputs(frame.columns)
    assert used == {"psi": "error", "theta": "error", "phi": "error"}
    out = transform_angles(frame, used, 5.0, "x")
    np.testing.assert_allclose(out["psi"], [0.5, 0.7])
    np.testing.assert_allclose(out["theta"], [0.0, 0.1])
    assert angle_inputs(["psi", "theta", "phi"]) == {"psi": "highpass", "theta": "raw", "phi": "raw"}
    assert angle_inputs(frame.columns, "raw")["theta"] == "raw"
    with pytest.raises(QuadfddError, match="no setpoint 'psi_ref'"):
        angle_inputs(["psi"], "error")
    with pytest.raises(QuadfddError, match="unknown angle mode"):
        angle_inputs(["psi"], "sideways")
    with pytest.raises(QuadfddError, match="has no setpoint theta_ref"):
        transform_angles(frame.drop(columns="theta_ref"), used, 5.0, "log.ulg")


def test_steady_stretches_keep_runs_apart():
    frame = pd.DataFrame({"steady": [True] * 12 + [False] + [True] * 5 + [False] + [True] * 10})
    parts = steady_stretches(frame, 10)
    assert [len(p) for p in parts] == [12, 10]
    assert parts[1].index[0] == 19


@pytest.mark.parametrize("options, message", [
    ({"envelope_margin": 1.0}, "FlightFDD: envelope_margin must be a finite number >= 0 and < 1; got 1.0"),
    ({"heading_tau": 0}, "heading_tau must be a finite number > 0"),
    ({"namer__contribution": "best"}, "Namer: contribution must be one of 'paper', 'complete', 'rbc'"),
    ({"monitor__alpha": 1.5}, "PCAMonitor: alpha must be a finite number > 0 and < 1"),
    ({"calibrator__unit": "run"}, "FlightFDD: calibrator__unit must be 'minute'"),
    ({"angles": "degrees"}, "angles must be one of"),
])
def test_bad_flight_options_are_refused_by_fit_in_one_sentence(logs, options, message):
    with pytest.raises(QuadfddError, match=message.replace("(", r"\(")):
        FlightFDD().set_params(**options).fit([read_log(logs["healthy"])])


def test_unfitted_model():
    with pytest.raises(NotFittedError):
        FlightFDD().save("x.zip")


# --------------------------------------------------------------------------------- bad input
def test_unarmed_log_has_no_segment(tmp_path):
    path = fs.write_hover_ulog(tmp_path / "ground.ulg", 4, duration=12, armed=False)
    with pytest.raises(QuadfddError, match="ground.ulg: no analysable segment: the vehicle is never armed"):
        diagnose_log(path)


def test_training_window_past_the_onset(tmp_path):
    path = fs.write_hover_ulog(tmp_path / "early.ulg", 5, duration=20, fault_at=8.0)
    with pytest.raises(QuadfddError, match="reach past the fault onset"):
        diagnose_log(path, train_seconds=10.0)


def test_model_with_angle_errors_refuses_a_log_without_setpoints(tmp_path, model):
    log = read_log(fs.write_hover_ulog(tmp_path / "h.ulg", 6, duration=15))
    log.frame = log.frame.drop(columns=schema.REFS)
    with pytest.raises(QuadfddError, match="h.ulg: the model uses the angle errors, but the log has no setpoint psi_ref"):
        model.diagnose(log)


# ------------------------------------------------------------------------- the pipeline options
def _hover_frame(n=400, seed=0, vc=False):
    rng = np.random.default_rng(seed)
    cols = {"t": np.arange(n) * 0.02, "psi": rng.normal(0, 0.01, n), "theta": rng.normal(0, 0.01, n),
            "phi": rng.normal(0, 0.01, n)}
    cols.update({c: rng.normal(0, 0.1, n) for c in schema.BODY_RATES})
    base = rng.normal(0, 0.05, n)
    for i in range(1, 5):
        cols[f"V{i}"] = 8 + base + rng.normal(0, 0.05, n)
        if vc:
            cols[f"Vc{i}"] = cols[f"V{i}"] + rng.normal(0, 0.01, n)
    return pd.DataFrame(cols)


def test_fine_auto_takes_residuals_where_the_data_have_them():
    from quadfdd.fdd.namer import Namer
    from quadfdd.fdd.stages import StageVariables
    from quadfdd.runs.pipeline import DoubleGranularityFDD
    from quadfdd.vehicle.airframe import quad_x
    from quadfdd.vehicle.params import HoverParams

    params = HoverParams(airframe=quad_x())
    with_vc = DoubleGranularityFDD(params=params, variables=StageVariables(fine="auto")).fit(_hover_frame(vc=True))
    assert with_vc.fine_used_ == {"motor": "residual"}
    assert with_vc.variables_["motor"] == ["r_drive1", "r_drive2", "r_drive3", "r_drive4"]
    without = DoubleGranularityFDD(params=params, variables=StageVariables(fine="auto")).fit(_hover_frame())
    assert without.fine_used_ == {"motor": "effectiveness"}
    assert set(without.variables_["motor"]) <= {f"r_{k}{i}" for k in ("eff", "trim") for i in range(1, 5)}
    assert "r_omega1" in without.skipped_["rotor"] and "h1" in without.skipped_["rotor"]
    with pytest.raises(QuadfddError, match="Namer: statistic_rule must be one of"):
        DoubleGranularityFDD(namer=Namer(statistic_rule="best")).fit(_hover_frame())


def test_isolating_rule_explains_with_t2_when_one_residual_dimension_is_left():
    from quadfdd.fdd.stages import score_stage
    from quadfdd.monitoring import PCAMonitor

    train = _hover_frame(seed=1)[schema.voltages(4)]
    mon = PCAMonitor(n_components=3, t2_limit="empirical", spe_limit="empirical").fit(train)
    test = _hover_frame(seed=2)[schema.voltages(4)].copy()
    test["V2"] += 0.5 * np.arange(len(test)) % 3  # a shift the residual direction sees
    larger = score_stage(mon, test, None, 3, "paper")
    isolating = score_stage(mon, test, None, 3, "paper", statistic_rule="isolating")
    assert isolating.statistic == "t2"
    if larger.statistic == "spe":  # with one residual dimension every SPE share is a squared loading
        shares = np.array([larger.contributions[c] for c in schema.voltages(4)])
        resid_dir = np.linalg.svd((train - train.mean()) / train.std(ddof=1), full_matrices=False)[2][-1]
        np.testing.assert_allclose(shares / shares.sum(), resid_dir ** 2 / np.sum(resid_dir ** 2), atol=1e-6)


# ------------------------------------------------------------------------------------ fleet
def test_fleet_serial_and_dask_give_identical_results(logs, model):
    pytest.importorskip("distributed")
    from quadfdd.flight.fleet import diagnose_fleet
    from quadfdd.parallel import dask_client

    paths = [str(logs[k]) for k in ("faulty", "healthy", "healthy2")] + ["missing.ulg"]
    serial = diagnose_fleet(paths, model, executor="serial")
    client = dask_client("local", workers=2, processes=False)
    try:
        dask = diagnose_fleet(paths, model, executor=client)
    finally:
        client.close()
    assert serial.scores == dask.scores and serial.errors == dask.errors
    assert len(serial.scores) == 3 and list(serial.errors) == ["missing.ulg"]
    assert "log file not found" in serial.errors["missing.ulg"]
    assert [r["log"] for r in serial.rows()] == ["faulty.ulg", "healthy.ulg", "healthy2.ulg"]
    own = diagnose_fleet(paths[:1], None, 10.0, executor="serial")  # each log trains on itself
    assert own.scores[0] == diagnose_log(paths[0], train_seconds=10.0).to_dict()


def test_expand_logs(tmp_path, logs):
    from quadfdd.flight.fleet import expand_logs

    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(QuadfddError, match=r"no flight log matches .*\(1 file\(s\), none .ulg"):
        expand_logs(str(tmp_path / "*"))
    with pytest.raises(QuadfddError, match="no flight log matches"):
        expand_logs(str(tmp_path / "nothing" / "*.ulg"))
    folder = logs["faulty"].parent
    assert [p.rsplit("/", 1)[-1] for p in expand_logs(str(folder / "*.ulg"))] == [
        "faulty.ulg", "healthy.ulg", "healthy2.ulg"]


# ------------------------------------------------------------------------------------- live
def test_live_monitor_fed_sample_by_sample_gives_the_offline_score(logs, model):
    """One causal scorer: the log's rows fed one at a time (live) give the episodes, explanations and
    verdict of the log scored at once (offline), the first alarm after the labelled onset."""
    from quadfdd.flight.live import LiveMonitor

    log = read_log(logs["faulty"], rate_hz=model.rate_hz_)
    offline = model.diagnose(log)
    for background in (False, True):
        mon = LiveMonitor(model, background=background)
        for rec in log.frame.to_dict("records"):
            mon.update(rec)
        summary = mon.summary()
        assert summary["episodes"] == [{k: e[k] for k in ("rule", "start_s", "confirmed_s", "stop_s")}
                                       for e in offline.episodes]
        assert (summary["status"], summary["components"]) == (offline.status, offline.components)
        assert mon.n_scored == offline.n_scored
        verdicts = [e for e in mon.events if e.kind == "verdict"]
        assert [v.data["components"] for v in verdicts] == [e["explanation"]["components"] for e in offline.episodes
                                                            if e["explanation"] is not None]
    late = [e for e in offline.episodes if e["start_s"] >= FAULT_AT - 0.5]
    assert late and late[0]["start_s"] - FAULT_AT < 0.5 and 1 in late[0]["explanation"]["components"]
    assert detection_over_limit(offline.diagnosis).size == offline.n_scored


def test_live_monitor_drops_duplicates_and_refuses_a_rate_far_from_the_model(logs, model):
    from quadfdd.flight.live import RATE_SAMPLES, LiveMonitor

    log = read_log(logs["faulty"], rate_hz=model.rate_hz_)
    recs = log.frame.to_dict("records")
    mon = LiveMonitor(model)
    for rec in recs[:50]:
        mon.update(rec)
        mon.update(rec)  # every sample twice: the copy does not move time forward
    assert mon.n_out_of_order == 50 and mon.n_seen == 100
    slow = LiveMonitor(model)
    with pytest.raises(QuadfddError, match="the stream sends samples at .* Hz, the model was fitted at"):
        for rec in recs[: 4 * (RATE_SAMPLES + 2): 4]:  # a quarter of the model's rate
            slow.update(rec)


def test_alarm_episodes_count_like_a_plain_loop():
    from quadfdd.flight.log_score import alarm_episodes

    rng = np.random.default_rng(5)
    for _ in range(50):
        over = rng.random(200) < 0.4
        k = int(rng.integers(1, 5))
        count, run, inside = 0, 0, False
        for v in over:
            run = run + 1 if v else 0
            if run >= k and not inside:
                count, inside = count + 1, True
            if not v:
                inside = False
        assert alarm_episodes(over, k) == count
