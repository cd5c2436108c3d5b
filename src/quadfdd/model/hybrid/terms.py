"""The minor-effect terms of the hybrid model (paper Eq. 5-6, Table 3) as data.

Each `Term` says which torque it is (effect and channel), which measured columns a linearizer
may use as regressors, how to compute its true value from the plant's state (the plant's own
torque functions, `quadfdd.plant.dynamics`, so that the signs are the simulator's), the signals
its closed form needs, and the paper's choice of method.

Regressors follow the entries of A, B the paper says each term changes: the body terms are
functions of two rates (a-entries), the roll and pitch rotor terms of one rate and the four
voltages (the rotor speeds enter through the voltages: b-entries and one a-entry), the yaw rotor
term of the voltages alone (b41..b44).

Characteristics (the selector's ``dynamic`` and ``analytic`` inputs) are *not* stored here: they
are measured on the training data by `quadfdd.model.hybrid.characteristics` (`HybridModel.fit` records
them in ``selection_``). A term keeps only what its formula needs, as data: ``signals``, the
columns its closed form reads at the same instant, and ``derivatives``, the columns whose time
derivative it needs (none of which counts as a same-instant column, see
`quadfdd.model.hybrid.characteristics`):

- body terms: two rates;
- roll / pitch rotor terms Jr·rate·ΣΩ: a rate and the rotor speeds Omega1..4 (measured by the
  simulated stand, absent from the paper's);
- yaw rotor term Jr·ΣΩ̇: the derivative of the rotor speeds;
- aerodynamic lag terms: the rotor speeds and the voltages.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadfdd.core import schema
from quadfdd.plant.dynamics import (
    RotorState,
    aerodynamic_torques,
    body_gyroscopic_torques,
    rotor_acceleration,
    rotor_gyroscopic_torques,
)
from quadfdd.plant.prior import aero_input_matrix
from quadfdd.vehicle.params import HoverParams

#: torque rows of the plant's functions, and the state rows (0-based) of the angular accelerations
AXES = schema.AXES
ACCEL_ROW = {"yaw": 3, "pitch": 4, "roll": 5}
RATE_COL = {"psi_dot": 3, "theta_dot": 4, "phi_dot": 5}


@dataclass(frozen=True)
class Term:
    """One minor-effect term of the full model (paper Eq. 3).

    Attributes
    ----------
    name : str
        Identifier, e.g. ``"body_roll"``.
    effect : {"body gyroscopic", "rotor gyroscopic", "aerodynamic lag"}
    channel : {"yaw", "pitch", "roll"}
        The angular acceleration the term adds to.
    formula : str
        The paper's notation (magnitude; the simulator's sign is in `value`).
    regressors : tuple of str
        Dataset columns the linearizer takes as inputs, in order.
    signals : tuple of str
        Dataset columns the closed form (`closed_form`) reads at the same instant, in order.
    derivatives : tuple of str
        Dataset columns whose time derivative the closed form needs (module docstring).
    paper_method : str
        The method of the paper's Table 3 ("" for a term the paper does not have).
    paper_entries : str
        The entries of A, B the paper says the term changes.
    """

    name: str
    effect: str
    channel: str
    formula: str
    regressors: tuple
    signals: tuple
    derivatives: tuple
    paper_method: str
    paper_entries: str

    @property
    def axis(self) -> int:
        """Index of the channel in the plant's torque rows (yaw, pitch, roll)."""
        return AXES.index(self.channel)

    def entries(self, n_motors: int) -> list[tuple[str, int, int]]:
        """(matrix, row, column) of every entry of A or B the term's regressors reach, 0-based."""
        row = ACCEL_ROW[self.channel]
        volts = schema.voltages(n_motors)
        return [("A", row, RATE_COL[r]) if r in RATE_COL else ("B", row, volts.index(r)) for r in self.regressors]

    def entry_names(self, n_motors: int) -> str:
        """The entries in the paper's 1-based notation, e.g. ``"a64, a65"``."""
        return ", ".join(f"{m.lower()}{r + 1}{c + 1}" for m, r, c in self.entries(n_motors))

    def value(self, params: HoverParams, rates, omega, volts) -> np.ndarray:
        """The term's true value (N·m) from rates (n, 3), rotor speeds and applied voltages (n, n_motors)."""
        if self.effect == "body gyroscopic":
            return body_gyroscopic_torques(params, rates)[:, self.axis]
        rotors = RotorState.healthy(params, rates.shape[0])
        if self.effect == "aerodynamic lag":
            prior = volts @ aero_input_matrix(params)[self.axis]
            return aerodynamic_torques(params, omega, rotors)[:, self.axis] - prior
        omega_dot = rotor_acceleration(params, omega, volts, rotors)
        return rotor_gyroscopic_torques(params, rates, omega, omega_dot, rotors)[:, self.axis]

    def closed_form(self, params: HoverParams):
        """The term as a function of its `signals`, ``f(values (n, len(signals))) -> (n,)``, or None.

        None when the formula needs a derivative (`derivatives`): it is not a function of
        same-instant values. The physics is the plant's own (`value`), fed from the signals.
        """
        if self.derivatives or not self.signals:
            return None
        names, m = list(self.signals), params.n_motors

        def f(x):
            x = np.atleast_2d(np.asarray(x, dtype=float))
            cols = dict(zip(names, x.T))
            zeros = np.zeros(x.shape[0])
            rates = np.column_stack([cols.get(r, zeros) for r in RATE_COL])
            omega = np.column_stack([cols.get(w, zeros) for w in schema.rotor_speeds(m)])
            volts = np.column_stack([cols.get(v, zeros) for v in schema.voltages(m)])
            if self.effect == "rotor gyroscopic":
                # the roll and pitch rows read the rotor speeds only, not their derivative
                rotors = RotorState.healthy(params, x.shape[0])
                return rotor_gyroscopic_torques(params, rates, omega, np.zeros_like(omega), rotors)[:, self.axis]
            return self.value(params, rates, omega, volts)

        return f

    def function(self, params: HoverParams):
        """The closed form in the regressors, ``f(inputs (n, k)) -> (n,)`` (for TSE), or None.

        None when the closed form needs a signal that is not a regressor (the rotor speeds of the
        rotor terms) or a derivative.
        """
        closed = self.closed_form(params)
        if closed is None or not set(self.signals) <= set(self.regressors):
            return None
        order = [self.regressors.index(s) for s in self.signals]
        return lambda x: closed(np.atleast_2d(x)[:, order])


def hover_terms(n_motors: int = schema.N_MOTORS_QUAD) -> tuple[Term, ...]:
    """The six minor-effect terms of the hover stand, in the order of the paper's Table 3."""
    v = tuple(schema.voltages(n_motors))
    w = tuple(schema.rotor_speeds(n_motors))
    return (
        Term("body_roll", "body gyroscopic", "roll", "(Jyy-Jzz) psi_dot theta_dot", ("psi_dot", "theta_dot"),
             ("psi_dot", "theta_dot"), (), "TSE", "a64, a65"),
        Term("body_pitch", "body gyroscopic", "pitch", "(Jzz-Jxx) psi_dot phi_dot", ("psi_dot", "phi_dot"),
             ("psi_dot", "phi_dot"), (), "TSE", "a54, a56"),
        Term("body_yaw", "body gyroscopic", "yaw", "(Jxx-Jyy) theta_dot phi_dot", ("theta_dot", "phi_dot"),
             ("theta_dot", "phi_dot"), (), "TSE", "a45, a46"),
        Term("rotor_roll", "rotor gyroscopic", "roll", "Jr theta_dot sum(Omega)", ("theta_dot",) + v,
             ("theta_dot",) + w, (), "TSFI", "b61..b64, a65"),
        Term("rotor_pitch", "rotor gyroscopic", "pitch", "-Jr phi_dot sum(Omega)", ("phi_dot",) + v,
             ("phi_dot",) + w, (), "TSFI", "b51..b54, a56"),
        Term("rotor_yaw", "rotor gyroscopic", "yaw", "Jr sum(dOmega/dt)", v,
             (), w, "SSI", "b41..b44"),
    )


def lag_terms(n_motors: int = schema.N_MOTORS_QUAD) -> tuple[Term, ...]:
    """Not in the paper: the aerodynamic torques' lag behind the voltages, one term per channel.

    The prior model takes thrust and drag proportional to the voltages, the steady state of the
    motors; the plant's torques follow the rotor speeds, which lag the voltages by the motor time
    constant. The difference τa(Ω) - τa(k_ω V) is a dynamic term of the voltages (zero in steady
    state), the largest error of the prior model at the stand's voltage jitter.
    """
    v = tuple(schema.voltages(n_motors))
    w = tuple(schema.rotor_speeds(n_motors))
    return tuple(Term(f"aero_lag_{ax}", "aerodynamic lag", ax, f"tau_a,{ax}(Omega) - tau_a,{ax}(k_omega V)", v,
                      w + v, (), "", "(not in the paper)") for ax in ("roll", "pitch", "yaw"))
