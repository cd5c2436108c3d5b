"""The compiled closed loop against the numpy loop of `simulate` on the same seeds."""

from __future__ import annotations

import numpy as np
import pytest

from quadfdd.core.errors import QuadfddError
from quadfdd.plant.faults import ActuatorStuck, RotorDamage, SensorBias, fault_preset
from quadfdd.plant.simulate import compiled_loop, simulate
from quadfdd.vehicle.airframe import airframe_preset
from quadfdd.vehicle.params import HoverParams
from quadfdd.vehicle.sensors import SensorConfig


def test_numba_is_there_so_that_nothing_here_skips():
    """numba is in the test extra: the equality of the two loops is always checked."""
    assert compiled_loop() is not None, "install numba (pip install 'quadfdd[test]'): the compiled loop is tested"

FIELDS = ("state", "angles", "rates", "volts", "volts_true", "volts_cmd", "omega", "fault_torque")


def _assert_same(kw):
    ours, ref = simulate(compiled=True, **kw), simulate(compiled=False, **kw)
    for name in FIELDS:
        a, b = getattr(ours, name), getattr(ref, name)
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(b).max()), err_msg=name)


def test_every_fault_kind_equals_the_numpy_loop():
    faults = [None, fault_preset("A", onset=0.3), fault_preset("B", onset=0.2), fault_preset("rotor:2"),
              ActuatorStuck(components=(3,), onset=0.4), SensorBias(components=("phi",), bias=0.01, drift=0.02,
                                                                   onset=0.1),
              fault_preset("motor:4", onset=0.5)]
    _assert_same(dict(faults=faults, samples=40, seed=3))


def test_vibration_reference_true_rates_and_another_airframe_equal_the_numpy_loop():
    vib = [RotorDamage(components=(1,), loss=0.2, imbalance=0.5, onset=0.2), None]
    _assert_same(dict(faults=vib, samples=30, seed=4))
    square = lambda t: (0.0, np.deg2rad(4) * np.sign(np.sin(3 * t)), 0.01 * t)  # noqa: E731
    _assert_same(dict(faults=2, samples=30, seed=5, reference=square, sensors=SensorConfig(rates="true",
                                                                                          encoder_step=0)))
    params = HoverParams(airframe=airframe_preset("quad-x"))  # other arms and spins than the stand's
    _assert_same(dict(faults=[None, fault_preset("rotor:3", onset=0.1)], samples=20, seed=6, params=params))


def test_a_reference_per_step_and_per_run_equals_the_numpy_loop():
    """The nonlinearity sweep's case: every run follows its own setpoint at every control step."""
    n_steps = (30 - 1) * 10 + 1
    t = np.arange(n_steps) / 500.0
    wave = np.deg2rad(0.3) * np.sin(np.outer(t, [1.0, 2.0, 3.0]))
    per_run = np.stack([wave, -wave[:, ::-1], 2 * wave], axis=1)  # (n_steps, 3 runs, 3)
    _assert_same(dict(faults=[None, fault_preset("A", onset=0.2), None], samples=30, seed=8, reference=per_run,
                      sensors=SensorConfig(rates="true", encoder_step=0), disturbance=0.0))
    _assert_same(dict(faults=24, samples=5, seed=9, reference=np.repeat(per_run[:41, :1], 24, axis=1)))  # threads
    ours = simulate(3, samples=30, seed=8, reference=per_run, compiled=True)
    assert not np.allclose(ours.state[0], ours.state[1])  # each run followed its own reference


def test_a_stand_with_restoring_stiffness_equals_the_numpy_loop():
    params = HoverParams(restoring_stiffness=(-0.9, -5.8, -7.5), restoring_offset=(-0.003, -0.014, -0.028))
    _assert_same(dict(faults=[None, fault_preset("A", onset=0.2)], samples=30, seed=10, params=params))
    plain = simulate(1, samples=30, seed=10)
    ours = simulate(1, samples=30, seed=10, params=params)
    assert not np.allclose(plain.state, ours.state)


def test_many_runs_split_over_threads_equal_the_numpy_loop():
    _assert_same(dict(faults=40, samples=6, seed=7))


def test_compiled_true_without_numba_is_a_clear_error(monkeypatch):
    import quadfdd.plant.simulate as sim

    monkeypatch.setattr(sim, "compiled_loop", lambda: None)
    with pytest.raises(QuadfddError, match=r"needs numba: pip install 'quadfdd\[speed\]'"):
        simulate(1, samples=2, compiled=True)
    assert simulate(1, samples=2).state.shape == (1, 2, 10)  # the default falls back to numpy

