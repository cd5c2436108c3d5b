"""The plant: prior model, full model, closed loop, faults, datasets; checked against independent math."""

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from scipy.integrate import solve_ivp

from quadfdd.cli import main
from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.plant.controller import LQRController
from quadfdd.plant.dynamics import RotorState, full_dynamics, quasi_static_dynamics
from quadfdd.plant.experiment import make_dataset
from quadfdd.plant.faults import MotorFault, RotorDamage, SensorBias, fault_preset
from quadfdd.plant.prior import prior_model, prior_offset
from quadfdd.plant.simulate import simulate
from quadfdd.vehicle.airframe import Airframe, airframe_preset, quad_x, quanser_hover
from quadfdd.vehicle.params import HoverParams, quanser_params
from quadfdd.vehicle.sensors import SensorConfig

P = HoverParams()


def test_prior_model_from_table5():
    a, b, c = prior_model(P)
    # independent: the paper's Eq. 1 written out by hand
    kf, kt, l, jxx, jyy, jzz = 0.1188, -0.0036, 0.197, 0.0552, 0.0552, 0.110
    expected = np.array([
        [kt / jzz, -kt / jzz, kt / jzz, -kt / jzz],
        [0, kf * l / jyy, 0, -kf * l / jyy],
        [kf * l / jxx, 0, -kf * l / jxx, 0],
    ])
    np.testing.assert_allclose(b[3:], expected, rtol=1e-12)
    np.testing.assert_allclose(b[:3], 0)
    assert b[3, 0] == pytest.approx(-0.0327, abs=1e-4)  # `docs/design-notes.md` § Errata: not the printed -0.0036
    assert b[5, 0] == pytest.approx(0.4240, abs=1e-4)
    np.testing.assert_array_equal(a[:3, 3:], np.eye(3))
    np.testing.assert_array_equal(c, np.hstack([np.eye(3), np.zeros((3, 3))]))


STIFF = HoverParams(restoring_stiffness=(-0.85, -5.8, -7.5), restoring_offset=(-0.003, -0.014, -0.028))


def test_restoring_moment_is_k_angle_plus_c_at_balanced_rotors():
    """Balanced voltages, no rates: no aerodynamic or gyroscopic torque is left, only J (k·angle + c)."""
    angles = np.deg2rad([[2.0, -3.0, 4.0]])
    xdot = quasi_static_dynamics(STIFF, np.concatenate([angles, np.zeros((1, 3))], axis=1), np.full((1, 4), 3.0))
    expected = np.array(STIFF.restoring_stiffness) * angles[0] + np.array(STIFF.restoring_offset)
    np.testing.assert_allclose(xdot[0, 3:], expected, rtol=1e-12)
    np.testing.assert_allclose(prior_offset(STIFF)[3:], STIFF.restoring_offset)
    np.testing.assert_array_equal(prior_offset(P), 0.0)


@pytest.mark.parametrize("params", [HoverParams(), quanser_params(), STIFF])
def test_jacobian_of_full_model_equals_prior(params):
    a, b, _ = prior_model(params)
    x0 = np.concatenate([np.deg2rad([0.3, 0.3, 0.3]), np.zeros(3)])
    u0 = np.full(4, params.v_base)
    h = 1e-6
    ja = np.column_stack([(quasi_static_dynamics(params, x0 + h * e, u0) - quasi_static_dynamics(params, x0 - h * e, u0))[0] / (2 * h)
                          for e in np.eye(6)])
    jb = np.column_stack([(quasi_static_dynamics(params, x0, u0 + h * e) - quasi_static_dynamics(params, x0, u0 - h * e))[0] / (2 * h)
                          for e in np.eye(4)])
    np.testing.assert_allclose(ja, a, rtol=1e-6, atol=1e-6 * np.abs(a).max())
    np.testing.assert_allclose(jb, b, rtol=1e-6, atol=1e-6 * np.abs(b).max())


def test_motor_steady_state_matches_prior_assumption():
    v = np.array([[2.0, 3.5, 5.0, 10.0]])
    rot = RotorState.healthy(P, 1)
    omega = P.k_omega * v
    x = np.concatenate([np.zeros((1, 6)), omega], axis=1)
    assert np.allclose(full_dynamics(P, x, v, rot)[0, 6:], 0, atol=1e-9)
    # time constant: linear first order, so the rate of change at Ω = 0 is k_omega V / tau_m
    x[:, 6:] = 0
    np.testing.assert_allclose(full_dynamics(P, x, v, rot)[0, 6:], P.k_omega * v[0] / P.tau_m, rtol=1e-12)


def test_rk4_matches_solve_ivp_closed_loop():
    # an independent closed loop: controller written here, plant integrated by scipy per control period
    sens = SensorConfig(encoder_step=0.0, rates="true", voltage_noise=0, omega_noise=0)
    ctl = LQRController()
    res = simulate(1, samples=1001, log_rate=500, sensors=sens, disturbance=0.0, controller=ctl)
    k = ctl.gain(P)
    ref = ctl.reference()
    rot = RotorState.healthy(P, 1)
    x = np.concatenate([np.zeros(6), np.full(4, P.omega_base)])
    dt = 1 / 500
    for _ in range(1000):
        v = np.clip(P.v_base + (ref - x[:6]) @ k.T, P.v_min, P.v_max)
        sol = solve_ivp(lambda t, z: full_dynamics(P, z[None], v[None], rot)[0], (0, dt), x,
                        rtol=1e-10, atol=1e-12, method="DOP853")
        x = sol.y[:, -1]
    assert res.t[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(res.state[0, -1, :6], x[:6], atol=1e-6)


def test_closed_loop_settles_at_setpoints():
    res = simulate(4, samples=201, seed=1)
    settled = res.state[:, res.t > 3.0, :3]
    np.testing.assert_allclose(np.rad2deg(settled.mean(axis=(0, 1))), 0.3, atol=0.05)
    # the rotors run near the base speed
    np.testing.assert_allclose(res.omega[:, res.t > 3.0].mean(), P.omega_base, rtol=0.05)


def test_damaged_rotor_gives_less_thrust_and_spins_faster():
    v = np.full((1, 4), P.v_base)
    loss = np.array([[0.3, 0, 0, 0]])
    dmg = RotorState.damaged(P, loss)
    # steady state of J dΩ/dt = G V − (De + c_Q) Ω, solved here by hand
    omega_ss = P.drive_gain * v / (P.emf_damping + dmg.drag)
    assert omega_ss[0, 0] > P.k_omega * P.v_base
    thrust = dmg.thrust * omega_ss
    assert thrust[0, 0] < P.kf * P.v_base
    np.testing.assert_allclose(thrust[0, 1:], P.kf * P.v_base, rtol=1e-12)
    # and the simulator agrees: rotor 1 spins faster in a fault-A run than healthy
    res = simulate([None, fault_preset("A")], samples=101, seed=2)
    late = res.t > 1.0
    ratio = res.omega[1, late].mean(0) / res.volts_true[1, late].mean(0)
    ratio_h = res.omega[0, late].mean(0) / res.volts_true[0, late].mean(0)
    assert ratio[0] > 1.1 * ratio_h[0] and ratio[2] > 1.05 * ratio_h[2]
    np.testing.assert_allclose(ratio[[1, 3]], ratio_h[[1, 3]], rtol=0.02)


def test_motor_fault_changes_applied_voltage():
    res = simulate([MotorFault(components=(1, 4), gain=0.8, bias=0.1, onset=0.5)], samples=101, seed=3)
    after, before = res.t >= 0.5, res.t < 0.5
    v, vc = res.volts_true[0], res.volts_cmd[0]
    np.testing.assert_allclose(v[after][:, [0, 3]], 0.8 * vc[after][:, [0, 3]] + 0.1, rtol=1e-12)
    np.testing.assert_allclose(v[after][:, [1, 2]], vc[after][:, [1, 2]])
    np.testing.assert_allclose(v[before], vc[before])


def test_sensor_bias_shifts_measured_not_true_angle():
    res = simulate([SensorBias(components=("phi",), bias=np.deg2rad(1.0))], samples=151, seed=4)
    late = res.t > 2.0
    meas = np.rad2deg(res.angles[0, late, 2].mean())
    true = np.rad2deg(res.state[0, late, 2].mean())
    assert meas == pytest.approx(0.3, abs=0.05)  # the loop holds the measured angle at the setpoint
    assert true == pytest.approx(-0.7, abs=0.05)  # so the true roll is off by the bias


def test_stuck_actuator_freezes_voltage():
    res = simulate([fault_preset("stuck:2", onset=0.4)], samples=101, seed=5)
    v = res.volts_true[0, res.t >= 0.4, 1]
    assert np.ptp(v) == 0


def test_seed_reproducible_and_vectorised_runs_independent():
    a = simulate([None, fault_preset("B")], samples=50, seed=7)
    b = simulate([None, fault_preset("B")], samples=50, seed=7)
    np.testing.assert_array_equal(a.volts, b.volts)
    c = simulate([None, fault_preset("B")], samples=50, seed=8)
    assert not np.array_equal(a.volts, c.volts)


def test_dataset_columns_and_labels():
    df = make_dataset(2, ["A", "B"], 1, samples=20, seed=0)
    assert len(df) == 4 * 20
    for col in ["run", "t", "fault", "psi", "theta", "phi", "V1", "V4", "Vc1", "psi_dot", "p", "q", "r", "Omega3",
                "psi_true", "p_true", "Omega1_true", "V2_true", "fault_severity", "fault_onset"]:
        assert col in df.columns
    assert df.groupby("run")["fault"].first().tolist() == ["healthy", "healthy", "A", "B"]
    assert df.loc[df.fault == "A", "fault_components"].iloc[0] == "1,3"
    assert df.loc[df.fault == "B", "fault_components"].iloc[0] == "1,4"
    assert schema.unit_of("Omega1_true") == "rad/s" and schema.unit_of("Vc3") == "V"
    assert schema.unit_of("q_true") == "rad/s" and schema.unit_of("theta_dot") == "rad/s"


def test_logged_body_rates_are_the_rotation_rate_of_the_simulated_attitude():
    """p, q, r against an independent computation: the body angular velocity ω of the skew matrix
    Rᵀ dR/dt, R the ZYX rotation (scipy) of the simulated true angles, dR/dt by finite differences at
    500 Hz. Tilted 0.2-0.25 rad, the Euler-angle rates differ from it by 0.07 rad/s; p, q, r by 1e-4."""
    from scipy.spatial.transform import Rotation

    res = simulate([None, fault_preset("A")], samples=400, log_rate=500.0, seed=3,
                   reference=lambda t: np.array([0.3, 0.2, -0.25]))
    frame = res.to_frame()
    for _, run in frame.groupby("run"):
        t = run["t"].to_numpy()
        rot = Rotation.from_euler("ZYX", run[schema.true_of(schema.ANGLES)].to_numpy()).as_matrix()
        skew = np.einsum("nji,njk->nik", rot, np.gradient(rot, t, axis=0))
        omega = np.c_[skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]][2:-2]           # p, q, r
        logged = run[schema.true_of(["p", "q", "r"])].to_numpy()[2:-2]
        euler = run[schema.true_of(["phi_dot", "theta_dot", "psi_dot"])].to_numpy()[2:-2]
        np.testing.assert_allclose(logged, omega, atol=3e-4)
        assert np.abs(euler - omega).max() > 0.05
    # the measured body rates: the measured angles and Euler-angle rates through the same relation
    np.testing.assert_allclose(frame[schema.BODY_RATES].to_numpy().reshape(res.body_rates.shape), res.body_rates)
    assert not np.allclose(frame["q"], frame["theta_dot"], atol=1e-3)


def test_airframes():
    q = quanser_hover()
    assert q.channels_of_motor(1) == ["yaw", "roll"]
    x = quad_x()
    m = x.torque_matrix(1.0, 1.0)
    # PX4 quad X: motor 1 front-right rolls left (negative), pitches nose up (positive), yaws + (CCW rotor)
    assert m[2, 0] < 0 and m[1, 0] > 0 and m[0, 0] > 0
    assert np.allclose(m.sum(axis=1), 0)  # balanced
    assert airframe_preset("quad-plus").n_motors == 4


@pytest.mark.parametrize("call, match", [
    (lambda: fault_preset("C"), "unknown fault"),
    (lambda: fault_preset("rotor:9").apply(__import__("quadfdd.plant.faults", fromlist=["x"]).FaultEffects(1, 4), 0), "1..4"),
    (lambda: simulate(1, samples=5, dt=-0.002), "dt"),
    (lambda: simulate(1, samples=0), "samples"),
    (lambda: simulate(1, samples=5, log_rate=37), "whole number"),
    (lambda: Airframe("bad", ("a", "b"), (1.0,), (0.0, 1.0), (1, -1), (1, 1, 1)), "roll_arm has 1"),
    (lambda: LQRController(q=(1, 2, 3)).gain(P), "6 entries"),
    (lambda: simulate(1, samples=5, x0=np.zeros(4)), "x0 must have 6"),
    (lambda: RotorDamage(components=(1,), loss=(0.3, 0.2)).apply(__import__("quadfdd.plant.faults", fromlist=["x"]).FaultEffects(1, 4), 0), "one per component"),
    (lambda: HoverParams(tau_m=10.0), "too long"),
    (lambda: airframe_preset("hexa"), "unknown airframe"),
])
def test_bad_input_gets_clear_error(call, match):
    with pytest.raises(QuadfddError, match=match):
        call()


def test_cli_simulate_csv_parquet_and_bad_path(tmp_path):
    runner = CliRunner()
    out = tmp_path / "d.csv"
    r = runner.invoke(main, ["simulate", "--healthy-runs", "1", "--fault", "B", "--runs", "1", "--samples", "10",
                             "--out", str(out)])
    assert r.exit_code == 0, r.output
    df = pd.read_csv(out)
    assert len(df) == 20 and set(df.fault) == {"healthy", "B"}
    pq = tmp_path / "d.parquet"
    r = runner.invoke(main, ["simulate", "--healthy-runs", "1", "--runs", "0", "--samples", "10", "--out", str(pq)])
    assert r.exit_code == 0, r.output
    assert len(pd.read_parquet(pq)) == 10
    r = runner.invoke(main, ["simulate", "--out", str(tmp_path / "nope" / "d.csv")])
    assert r.exit_code == 2 and "does not exist" in r.output
    r = runner.invoke(main, ["simulate", "--fault", "Z", "--out", str(tmp_path / "z.csv")])
    assert r.exit_code == 2 and "unknown fault 'Z'" in r.output


def test_rotor_imbalance_adds_vibration_at_rotor_frequency():
    sens = SensorConfig(encoder_step=0.0, rates="true", voltage_noise=0, omega_noise=0)
    kw = dict(samples=1001, log_rate=500, sensors=sens, disturbance=0.0, seed=3)
    calm = simulate([RotorDamage(components=(1,), loss=0.2)], **kw)
    shaky = simulate([RotorDamage(components=(1,), loss=0.2, imbalance=0.5)], **kw)
    late = calm.t > 1.0
    # the rotating torque shows as extra roll/pitch rate variance; yaw rate hardly changes
    extra = shaky.state[0, late, 4:6].std(axis=0) / calm.state[0, late, 4:6].std(axis=0)
    assert np.all(extra > 1.5)
    np.testing.assert_allclose(shaky.state[0, late, 3].std(), calm.state[0, late, 3].std(), rtol=0.5)
    # the mean behaviour (thrust loss) is the same
    np.testing.assert_allclose(shaky.state[0, late, :3].mean(0), calm.state[0, late, :3].mean(0), atol=2e-4)


def test_reference_as_setpoints_per_step_and_per_run():
    """A reference array sampled at each control step drives the loop as the same callable does, and a
    reference per run drives each run as if it ran alone."""
    n_steps = (40 - 1) * 10 + 1  # 40 samples at 50 Hz, 10 control steps each
    t = np.arange(n_steps) / 500.0
    wave = np.deg2rad(0.3) + np.deg2rad(0.5) * np.sin(np.outer(t, [1.0, 2.0, 3.0]))
    kw = dict(samples=40, seed=3, compiled=False, disturbance=0.0)
    by_call = simulate(2, reference=lambda s: wave[int(round(s * 500))], **kw)
    by_array = simulate(2, reference=wave, **kw)
    np.testing.assert_array_equal(by_call.state, by_array.state)
    per_run = np.stack([wave, wave[:, ::-1]], axis=1)  # (n_steps, 2 runs, 3)
    both = simulate(2, reference=per_run, **kw)
    alone = simulate(1, reference=wave[:, ::-1], **kw)
    np.testing.assert_allclose(both.state[1], alone.state[0], rtol=1e-12, atol=1e-15)
    assert not np.allclose(both.state[0], both.state[1])
    with pytest.raises(QuadfddError, match="setpoints of shape"):
        simulate(2, reference=wave[:-1], **kw)


def test_x0_may_give_the_rotor_speeds():
    p = HoverParams()
    x0 = np.concatenate([np.zeros(6), np.full(p.n_motors, 0.9 * p.omega_base)])
    run = simulate(1, samples=3, x0=x0, compiled=False)
    np.testing.assert_array_equal(run.state[0, 0], x0)
    with pytest.raises(QuadfddError, match="x0 must have 6 entries"):
        simulate(1, samples=3, x0=np.zeros(7))
