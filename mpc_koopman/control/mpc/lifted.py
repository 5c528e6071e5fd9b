"""The MPC on a lifted (Korda-Mezic) predictor (:mod:`mpc_koopman.models.lifted`).

``LiftedMPC`` is the MPC on that predictor: the condensed QP (or any form of
:class:`~mpc_koopman.control.mpc.MPC`) of the lifted linear model with the state weight C' Q C
(C = [I 0] reads x from z) and the same as terminal weight. The QP is in the inputs only; the
lifted dimension enters only matrices worked out once (the prediction matrices) and the
lift of each state, so its size, and nearly its time per step, do not grow with the basis.
"""

import numpy as np

from mpc_koopman.control.mpc.controller import MPC
from mpc_koopman.core.validation import as_array
from mpc_koopman.models.lifted import LiftedModel

__all__ = ["LiftedMPC"]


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
        Of :class:`~mpc_koopman.control.mpc.MPC` (``solver``, ``form``, ``soft_state``, ...).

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
