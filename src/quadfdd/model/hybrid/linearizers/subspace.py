"""SSI: subspace identification of a discrete-time linear state-space model (PO-MOESP).

Model, in deviations from the training means when ``center=True``::

    x[k+1] = A x[k] + B u[k]
    y[k]   = C x[k] + D u[k]

Algorithm (Verhaegen & Verdult 2007, *Filtering and System Identification*, §9.6, PO-MOESP):

1. block Hankel matrices of past and future inputs and outputs with `n_block_rows` block rows,
   columns from every run side by side;
2. LQ factorisation of ``[U_f; U_p; Y_p; Y_f]`` (a QR of its transpose); the block ``L32`` spans
   the extended observability matrix, with past inputs and outputs as instruments so that white
   output noise does not bias it;
3. economy SVD of ``L32``: the order is given or taken at the largest gap of the singular values;
   C is the first block row of the observability matrix, A comes from its shift invariance;
4. B, D and one initial state per run by linear least squares on the outputs (the outputs are
   linear in them once A and C are known).

Why not `nfoursid`: its ``system_identification`` takes a full SVD whose right factor is
n_samples × n_samples (72 MB of memory at 3000 samples, 0.8 GB at 10 000), too much for the
training sets of the hybrid model; the tests check this implementation against it on small data.

`predict` simulates the model from the inputs alone (an output-error prediction, no Kalman
correction from measured outputs), starting at the steady state of the first input sample
unless told otherwise: the hybrid model must predict the term from the measured voltages.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import Interval
from quadfdd.model._checks import as_float_array, as_samples, as_target, positive_int
from quadfdd.model.hybrid.linearizers.base import Linearizer


class SSI(Linearizer):
    """Discrete-time linear state-space model of a dynamic term, identified by PO-MOESP.

    Parameters
    ----------
    order : int, optional
        State dimension; chosen at the largest gap of ``singular_values_`` when None.
    n_block_rows : int
        Block rows of the Hankel matrices (past and future horizon, in samples); must exceed the
        order.
    dt : float
        Sampling period of the data (s); used by `to_continuous`.
    center : bool
        Identify an affine model: deviations from the training means, plus a constant output
        offset fitted with B and D (an operating point that is not zero, such as hover voltages).

    Attributes
    ----------
    A_ : ndarray of shape (order_, order_)
    B_ : ndarray of shape (order_, n_features)
    C_ : ndarray of shape (n_outputs, order_)
    D_ : ndarray of shape (n_outputs, n_features)
    singular_values_ : ndarray of shape (n_block_rows * n_outputs,)
        Singular values of the observability block; a gap after ``order_`` of them marks the order.
    input_mean_ : ndarray of shape (n_features,)
        Input operating point (training means; zeros without `center`).
    target_mean_ : ndarray of shape (n_outputs,)
        Output at the input operating point in steady state (zeros without `center`).
    order_ : int
    n_features_in_ : int
    n_outputs_ : int
    """

    method = "SSI"
    dynamic = True
    _saved_params = ("order", "n_block_rows", "dt", "center")
    _fitted_arrays = ("A_", "B_", "C_", "D_", "singular_values_", "input_mean_", "target_mean_")
    _fitted_scalars = Linearizer._fitted_scalars + ("order_",)
    _parameter_constraints = {"order": [None, Interval(1, None, whole=True)], "n_block_rows": [Interval(2, None, whole=True)],
                              "dt": [Interval(0, None, closed="neither")], "center": [bool]}

    def __init__(self, order=None, n_block_rows=10, dt=1.0, center=True):
        self.order = order
        self.n_block_rows = n_block_rows
        self.dt = dt
        self.center = center

    @property
    def eigenvalues_(self) -> np.ndarray:
        """Eigenvalues of ``A_`` (discrete-time poles), shape (order_,)."""
        self._check_fitted()
        return np.linalg.eigvals(self.A_)

    def fit(self, inputs, target) -> SSI:
        """Identify (A, B, C, D) from input and output time series.

        Parameters
        ----------
        inputs : array-like of shape (n_t, n_features), or a list of them (one per run)
            Input series sampled every `dt`.
        target : array-like of shape (n_t,) or (n_t, n_outputs), or a list matching `inputs`
            The term's series.

        Returns
        -------
        self
        """
        us, ys, target_ndim = _runs(inputs, target)
        self._validate_params()
        s = int(self.n_block_rows)
        m, ell = us[0].shape[1], ys[0].shape[1]
        u_mean = np.mean(np.vstack(us), axis=0) if self.center else np.zeros(m)
        y_mean = np.mean(np.vstack(ys), axis=0) if self.center else np.zeros(ell)
        us = [u - u_mean for u in us]
        ys = [y - y_mean for y in ys]

        gamma, sv = _observability(us, ys, s, bool(self.center))
        order = self._order(sv, s, ell)
        gamma = gamma[:, :order] * np.sqrt(sv[:order])
        c = gamma[:ell]
        a = np.linalg.lstsq(gamma[:-ell], gamma[ell:], rcond=None)[0]
        b, d, offset = _input_matrices(a, c, us, ys, bool(self.center))

        self.A_, self.B_, self.C_, self.D_ = a, b, c, d
        self.singular_values_ = sv
        self.input_mean_, self.target_mean_ = u_mean, y_mean + offset
        self.order_ = int(order)
        self.n_features_in_, self.n_outputs_, self.target_ndim_ = int(m), int(ell), int(target_ndim)
        return self

    def predict(self, inputs, initial_state="steady"):
        """Simulate the identified model from the inputs.

        Parameters
        ----------
        inputs : array-like of shape (n_t, n_features), or a list of them
        initial_state : {"steady", "zero"} or array-like of shape (order_,)
            ``"steady"``: the equilibrium for the first input sample (the term starts at rest);
            ``"zero"``: the state of the training means; or an explicit state.

        Returns
        -------
        ndarray of shape (n_t,) or (n_t, n_outputs), or a list of them for a list of runs
        """
        self._check_fitted()
        if isinstance(inputs, (list, tuple)):
            return [self.predict(u, initial_state) for u in inputs]
        u = as_samples("inputs", inputs, n_features=self.n_features_in_) - self.input_mean_
        x0 = self._initial_state(u[0], initial_state)
        y = _simulate(self.A_, self.B_, self.C_, self.D_, u, x0) + self.target_mean_
        return self._shape_output(y)

    def to_continuous(self) -> tuple[np.ndarray, np.ndarray]:
        """The continuous-time (Ac, Bc) whose zero-order-hold discretisation at `dt` is (A_, B_).

        C_ and D_ carry over unchanged.

        Returns
        -------
        Ac : ndarray of shape (order_, order_)
        Bc : ndarray of shape (order_, n_features)
        """
        self._check_fitted()
        n, m = self.B_.shape
        block = np.block([[self.A_, self.B_], [np.zeros((m, n)), np.eye(m)]])
        log = scipy.linalg.logm(block) / self.dt
        if np.max(np.abs(np.imag(log))) > 1e-8 * max(1.0, np.max(np.abs(log))):
            raise QuadfddError(
                "the identified A_ has eigenvalues on the negative real axis, so no continuous-time "
                "model samples to it; identify with a shorter dt or a lower order"
            )
        log = np.real(log)
        return log[:n, :n], log[:n, n:]

    # -- internals --------------------------------------------------------------------------------

    def _order(self, sv: np.ndarray, s: int, ell: int) -> int:
        max_order = (s - 1) * ell
        if self.order is not None:
            order = positive_int("order", self.order)
            if order > max_order:
                raise QuadfddError(
                    f"order {order} needs n_block_rows >= {-(-order // ell) + 1} (got {s}); raise n_block_rows")
            return order
        floor = np.finfo(float).tiny
        gaps = np.log(np.maximum(sv[:max_order], floor)) - np.log(np.maximum(sv[1:max_order + 1], floor))
        return int(np.argmax(gaps)) + 1

    def _initial_state(self, u0: np.ndarray, initial_state) -> np.ndarray:
        n = self.order_
        if isinstance(initial_state, str):
            if initial_state == "zero":
                return np.zeros(n)
            if initial_state == "steady":
                try:
                    return np.linalg.solve(np.eye(n) - self.A_, self.B_ @ u0)
                except np.linalg.LinAlgError:
                    raise QuadfddError(
                        "the identified model has a pole at 1 (an integrator), so it has no steady "
                        "state; pass initial_state='zero' or an explicit state"
                    ) from None
            raise QuadfddError(f"initial_state must be 'steady', 'zero' or a state vector, got {initial_state!r}")
        x0 = as_float_array("initial_state", initial_state, ndim=1)
        if x0.shape != (n,):
            raise QuadfddError(f"initial_state must have {n} values (the model order), got {x0.shape[0]}")
        return x0


def _runs(inputs, target):
    """Validated runs: lists of (n_t, m) inputs and (n_t, ell) targets, and the target's ndim."""
    many = isinstance(inputs, (list, tuple))
    if many != isinstance(target, (list, tuple)) or (many and len(inputs) != len(target)):
        raise QuadfddError("give inputs and target both as arrays, or both as lists of the same number of runs")
    if many and not inputs:
        raise QuadfddError("the list of runs is empty")
    pairs = list(zip(inputs, target)) if many else [(inputs, target)]
    us, ys = [], []
    for k, (u, y) in enumerate(pairs):
        name = f"inputs[{k}]" if many else "inputs"
        u = as_samples(name, u)
        ys.append(as_target(name.replace("inputs", "target"), y, u.shape[0]))
        us.append(u)
    if len({u.shape[1] for u in us}) > 1 or len({y.shape[1] for y in ys}) > 1:
        raise QuadfddError("all runs must have the same input and target columns")
    return us, ys, int(np.ndim(pairs[0][1]))


def _block_hankel(x: np.ndarray, start: int, s: int, n_cols: int) -> np.ndarray:
    """Rows x[start + i + j] for block row i < s and column j < n_cols: shape (s * d, n_cols)."""
    return np.vstack([x[start + i:start + i + n_cols].T for i in range(s)])


def _observability(us, ys, s: int, constant: bool) -> tuple[np.ndarray, np.ndarray]:
    """Left singular vectors and singular values of the PO-MOESP block L32.

    With `constant`, a row of ones leads the LQ factorisation, which projects a constant offset
    out of every block: what remains of the operating point after centering (the sample means
    differ from the equilibrium by the start transient over the run length) would otherwise
    show up as a spurious mode at 1.
    """
    m, ell = us[0].shape[1], ys[0].shape[1]
    blocks = []
    for u, y in zip(us, ys):
        n_cols = u.shape[0] - 2 * s + 1
        if n_cols < 1:
            raise QuadfddError(f"a run of {u.shape[0]} samples is shorter than 2 * n_block_rows = {2 * s}")
        blocks.append(np.vstack([_block_hankel(u, s, s, n_cols), _block_hankel(u, 0, s, n_cols),
                                 _block_hankel(y, 0, s, n_cols), _block_hankel(y, s, s, n_cols)]))
    hankel = np.hstack(blocks)
    r0 = int(constant)
    if constant:
        hankel = np.vstack([np.ones((1, hankel.shape[1])), hankel])
    n_rows = hankel.shape[0]
    if hankel.shape[1] < n_rows:
        raise QuadfddError(
            f"SSI with n_block_rows={s} needs at least {n_rows + 2 * s - 1} samples, got fewer; "
            "use more data or fewer block rows"
        )
    lower = np.linalg.qr(hankel.T, mode="r").T
    r1, r2 = r0 + s * m, s * (m + ell)
    l32 = lower[r1 + r2:, r1:r1 + r2]
    left, sv, _ = np.linalg.svd(l32, full_matrices=False)
    return left, sv


@np.errstate(over="ignore", invalid="ignore")  # an unstable A_ overflows: checked below, one clear error
def _input_matrices(a, c, us, ys, constant: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """B, D and a constant output offset (zero unless `constant`) by least squares on the outputs.

    One initial state per run is estimated alongside and dropped.
    """
    n, ell, m = a.shape[0], c.shape[0], us[0].shape[1]
    n_runs = len(us)
    n_offset = ell if constant else 0
    rows = []
    for r, (u, y) in enumerate(zip(us, ys)):
        n_t = u.shape[0]
        # y[k] = C A^k x0 + sum_{j<k} C A^(k-1-j) B u[j] + D u[k], linear in x0, vec(B), vec(D)
        # B u[k] = (u[k]^T kron I_n) vec(B), vec stacking columns
        kicks = np.einsum("kj,il->kijl", u, np.eye(n)).reshape(n_t, n, m * n)
        free = np.empty((n_t, n, n))           # A^k
        forced = np.empty((n_t, n, n * m))     # d x[k] / d vec(B)
        power, state = np.eye(n), np.zeros((n, n * m))
        for k in range(n_t):
            free[k], forced[k] = power, state
            power = a @ power
            state = a @ state + kicks[k]
        reg = np.zeros((n_t, ell, n_runs * n + n * m + ell * m + n_offset))
        reg[:, :, r * n:(r + 1) * n] = c @ free
        reg[:, :, n_runs * n:n_runs * n + n * m] = c @ forced
        reg[:, :, n_runs * n + n * m:n_runs * n + n * m + ell * m] = np.einsum(
            "kj,il->kijl", u, np.eye(ell)).reshape(n_t, ell, m * ell)
        if constant:
            reg[:, :, -ell:] = np.eye(ell)
        rows.append((reg.reshape(n_t * ell, -1), y.reshape(-1)))
    design = np.vstack([r[0] for r in rows])
    if not np.all(np.isfinite(design)):
        raise QuadfddError(
            "the identified A_ is unstable enough that its powers overflow over a run; use a lower "
            "order, more block rows or shorter runs"
        )
    theta = np.linalg.lstsq(design, np.concatenate([r[1] for r in rows]), rcond=None)[0]
    b = theta[n_runs * n:n_runs * n + n * m].reshape(n, m, order="F")
    d = theta[n_runs * n + n * m:n_runs * n + n * m + ell * m].reshape(ell, m, order="F")
    offset = theta[n_runs * n + n * m + ell * m:] if constant else np.zeros(ell)
    return b, d, offset


def _simulate(a, b, c, d, u: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """Outputs of the state-space model for inputs u (n_t, m) from state x0: shape (n_t, ell)."""
    drive = u @ b.T
    states = np.empty((u.shape[0], a.shape[0]))
    x = x0
    for k in range(u.shape[0]):
        states[k] = x
        x = a @ x + drive[k]
    return states @ c.T + u @ d.T
