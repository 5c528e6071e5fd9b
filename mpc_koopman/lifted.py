"""The lifted (Korda-Mezic) predictor: a nonlinear lift of the state with the input entering
linearly, and the MPC on it.

EDMD with control (Korda and Mezic, Automatica 2018): lift the state alone, z = psi(x) (a
basis of :mod:`~mpc_koopman.basis` on x, without its constant, so z = [x, phi(x)] and x is
read back as its first nx entries), and fit by least squares

    z_{t+1} = A z_t + B u_t + c          A (nz, nz), B (nz, nu), c (nz,)

on every transition of the episodes, z_{t+1} = psi(x_{t+1}) (+ ridge on [A B c]). The paper's
joint basis on [x, u] (:class:`~mpc_koopman.EDMD`) stays the default of the toolkit; this is
the other option.

:class:`LiftedMPC` is the MPC on that predictor: the condensed QP (or any form of
:class:`~mpc_koopman.mpc.MPC`) of the lifted linear model with the state weight C' Q C
(C = [I 0] reads x from z) and the same as terminal weight. The QP is in the inputs only; the
lifted dimension enters only matrices worked out once (the prediction matrices) and the
lift of each state, so its size, and nearly its time per step, do not grow with the basis.
"""

from dataclasses import dataclass

import numpy as np

from .basis import get as get_basis
from .edmd import check_episodes, episodes_digest
from .errors import ArgumentError
from .linear_model import LinearModel
from .mpc import MPC
from .validation import as_array, check_scalar

__all__ = ["LiftedModel", "fit_lifted", "LiftedMPC"]


@dataclass(frozen=True, eq=False)
class LiftedModel:
    """z+ = A z + B u + c on z = psi(x) (module docstring).

    Attributes
    ----------
    A : ndarray, (nz, nz)
    B : ndarray, (nz, nu)
    c : ndarray, (nz,)
    basis : Basis
        Fitted to the nx states; its features are [1, x, phi(x)] and z drops the 1.
    nx : int
    dt : float
        Seconds per step.
    data_digest : str
        Of the training episodes (:func:`~mpc_koopman.edmd.episodes_digest`).
    """

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    basis: object
    nx: int
    dt: float = 1.0
    data_digest: str = ""

    @property
    def nz(self):
        return len(self.c)

    @property
    def nu(self):
        return self.B.shape[1]

    def lift(self, X):
        """z (nz,) of a state x (nx,), or Z (k, nz) of states X (k, nx)."""
        X = np.asarray(X, dtype=float)
        return self.basis.transform(np.atleast_2d(X))[:, 1:].reshape(*X.shape[:-1], self.nz)

    def rollout(self, x0, U):
        """States X (T+1, nx) from x0 (nx,) under the inputs U (T, nu), open loop in z."""
        z, out = self.lift(x0), [np.asarray(x0, dtype=float)]
        for u in np.asarray(U, dtype=float):
            z = self.A @ z + self.B @ u + self.c
            out.append(z[: self.nx].copy())
        return np.array(out)

    def linear(self):
        """The lifted model as a LinearModel on z (what the MPC runs on; its file is the
        lifted model's, without the lift)."""
        return LinearModel(self.A, self.B, self.c, dt=self.dt, basis=self.basis.spec,
                           data_digest=self.data_digest)

    def save(self, path):
        """Save :meth:`linear` (a LinearModel file of the lifted dynamics)."""
        self.linear().save(path)


def fit_lifted(episodes, basis="rbf:n_centers=50,kind=thinplate", ridge=0.0, dt=1.0):
    """Fit a :class:`LiftedModel` on ``episodes`` [(X (T+1, nx), U (T, nu)), ...].

    ``basis``: a spec of :mod:`~mpc_koopman.basis` (or a Basis), fitted to the states of the
    episodes; ``ridge`` >= 0 on [A B c]. Raises as :func:`~mpc_koopman.edmd.check_episodes`
    for bad episodes, ArgumentError for a bad basis or ridge.
    """
    episodes, nx, nu = check_episodes(episodes)
    ridge = float(check_scalar(ridge, "ridge", low=0.0))
    psi = get_basis(basis) if isinstance(basis, str) else basis
    X_all = np.concatenate([X for X, _ in episodes])
    psi.fit(X_all)
    Z_now, Z_next, U = [], [], []
    for X, Ue in episodes:
        F = psi.transform(X)[:, 1:]
        Z_now.append(F[:-1])
        Z_next.append(F[1:])
        U.append(Ue)
    Z_now, Z_next, U = (np.concatenate(a) for a in (Z_now, Z_next, U))
    nz = Z_now.shape[1]
    Phi = np.hstack([Z_now, U, np.ones((len(U), 1))])
    G = Phi.T @ Phi + ridge * np.eye(Phi.shape[1])
    W = np.linalg.lstsq(G, Phi.T @ Z_next, rcond=None)[0]  # (nz + nu + 1, nz)
    if not np.isfinite(W).all():
        raise ArgumentError("the lifted least squares gave non-finite coefficients")
    return LiftedModel(W[:nz].T.copy(), W[nz:nz + nu].T.copy(), W[-1].copy(), psi, nx, dt,
                       episodes_digest(episodes))


class _SteadyInput:
    """The fallback of a :class:`LiftedMPC`: the steady input of the lifted model at the
    reference, in the box (an LQR on the lifted model may not exist)."""

    def __init__(self, model, u_min, u_max):
        self.model, self.u_min, self.u_max = model, u_min, u_max

    def control(self, z, z_ref):
        return np.clip(self.model.steady_input(z_ref), self.u_min, self.u_max)


class LiftedMPC:
    """MPC on a :class:`LiftedModel`; ``control(x, x_ref)`` takes physical states (nx,).

    Parameters
    ----------
    model : LiftedModel
    Q : array_like, (nx, nx)
        Weight of the physical state.
    R : array_like, (nu, nu)
    horizon : int
    u_min, u_max : array_like, (nu,) or float
    x_min, x_max : array_like, (nx,) or float, optional
        Bounds of the physical state (on z's first nx entries).
    **options
        Of :class:`~mpc_koopman.mpc.MPC` (``solver``, ``form``, ``soft_state``, ...).

    Attributes
    ----------
    mpc : MPC
        The MPC on the lifted linear model (its ``status``, plans and counters).
    """

    def __init__(self, model, Q, R, horizon, u_min, u_max, x_min=None, x_max=None, **options):
        if not isinstance(model, LiftedModel):
            raise TypeError(f"model must be a LiftedModel, got {type(model).__name__}")
        self.model, nx, nz = model, model.nx, model.nz
        Q = as_array(Q, "Q", shape=(nx, nx))
        C = np.hstack([np.eye(nx), np.zeros((nx, nz - nx))])
        Qz = C.T @ Q @ C
        bounds = {}
        for name, b, fill in (("x_min", x_min, -np.inf), ("x_max", x_max, np.inf)):
            if b is not None:
                full = np.full(nz, fill)
                full[:nx] = np.broadcast_to(as_array(b, name, finite=False), (nx,))
                bounds[name] = full
        linear = model.linear()
        lo = np.broadcast_to(as_array(u_min, "u_min", finite=False), (model.nu,))
        hi = np.broadcast_to(as_array(u_max, "u_max", finite=False), (model.nu,))
        options.setdefault("fallback", _SteadyInput(linear, lo, hi))
        self.mpc = MPC(linear, Qz, R, horizon, u_min, u_max, terminal=Qz, **bounds, **options)
        self.u_min, self.u_max = self.mpc.u_min, self.mpc.u_max
        self._ref = self._z_ref = None

    @property
    def status(self):
        return self.mpc.status

    def control(self, x, x_ref):
        """The first input (nu,) of the plan from the physical state ``x`` to ``x_ref``."""
        x = as_array(x, "x", shape=(self.model.nx,), finite=False)
        return self.mpc.control(self.model.lift(x), self._lifted_reference(x_ref))

    def _lifted_reference(self, x_ref):
        if x_ref is not self._ref:
            ref = as_array(x_ref, "x_ref", shape=(self.model.nx,))
            self._ref, self._z_ref = x_ref, self.model.lift(ref)
        return self._z_ref

    def reset(self):
        self.mpc.reset()
