"""The first-order motor model against its analytic responses."""

from __future__ import annotations

import numpy as np
import pytest

from quadfdd.core.errors import QuadfddError
from quadfdd.vehicle.motor import MotorLag, first_order_lag


def test_step_response_is_the_analytic_exponential():
    model, dt = MotorLag(k_omega=100.0, tau=0.05), 0.002
    volts = np.r_[0.0, np.full(500, 3.0)]  # zero, then a 3 V step held from the first interval on
    omega = model.simulate(volts, dt)
    t = np.arange(volts.size) * dt
    # the step is applied over [t1, ...): Omega(t) = 300 (1 - exp(-(t - t1)/tau)) at the sample times
    expected = np.where(t >= dt, 300.0 * (1 - np.exp(-(t - dt) / 0.05)), 0.0)
    np.testing.assert_allclose(omega, expected, atol=1e-9)


def test_simulate_starts_at_steady_state_and_matches_step():
    model, dt = MotorLag(), 0.01
    rng = np.random.default_rng(0)
    volts = rng.uniform(0, 12, size=(200, 3))
    omega = model.simulate(volts, dt)
    np.testing.assert_allclose(omega[0], model.k_omega * volts[0])
    stepped = [model.k_omega * volts[0]]
    for k in range(1, 200):
        stepped.append(model.step(stepped[-1], volts[k - 1], dt))
    np.testing.assert_allclose(omega, np.array(stepped), rtol=1e-12)


def test_lag_is_the_simulators_rotor_under_the_voltages_it_applied():
    # independent: the simulator integrates J dOmega/dt = drive_gain V - (emf + c_Q) Omega by RK4 with each
    # voltage held over its control period, and logs the state before the new voltage acts
    from quadfdd.plant.simulate import simulate
    from quadfdd.vehicle.params import HoverParams

    params = HoverParams()
    run = simulate([None], samples=400, log_rate=500, seed=0)
    volts, omega = run.volts_true[0], run.state[0][:, -params.n_motors:]
    lagged, _ = first_order_lag(params.k_omega * volts, run.dt, params.tau_m, state=omega[:1])
    np.testing.assert_allclose(lagged, omega, rtol=1e-7)
    # the same recursion one sample ahead (each sample's own voltage already acting) is 3 % off
    ahead, _ = first_order_lag(params.k_omega * volts[1:], run.dt, params.tau_m, state=omega[1:2])
    assert np.abs(ahead[:-1] - omega[2:]).max() > 1e-2 * np.abs(omega).max()


def test_lag_in_chunks_is_the_lag_of_the_whole_signal():
    x = np.random.default_rng(1).normal(size=(300, 2))
    whole, _ = first_order_lag(x, 0.01, 0.05)
    parts, state = [], None
    for chunk in np.array_split(x, [1, 7, 150]):
        y, state = first_order_lag(chunk, 0.01, 0.05, state if state is not None else x[:1])
        parts.append(y)
    np.testing.assert_allclose(np.vstack(parts), whole, rtol=1e-12)
    np.testing.assert_array_equal(first_order_lag(x, 0.01, 0.0)[0], x)  # no motor: no lag


def test_default_is_920_kv_at_80_percent():
    assert MotorLag().k_omega == pytest.approx(920 * 2 * np.pi / 60 * 0.8)
    assert MotorLag().to_dict() == {"k_omega": pytest.approx(77.07, abs=0.01), "tau": 0.05}


@pytest.mark.parametrize("kwargs", [{"tau": 0.0}, {"k_omega": -1.0}, {"tau": float("nan")}])
def test_invalid_parameters(kwargs):
    with pytest.raises(QuadfddError, match="must be a positive number"):
        MotorLag(**kwargs)
