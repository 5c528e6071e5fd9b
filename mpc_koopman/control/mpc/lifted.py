"""The MPC on a lifted (Korda-Mezic) predictor (:mod:`mpc_koopman.models.lifted`).

``LiftedMPC`` is the MPC engine on that predictor: any linear formulation of
:class:`~mpc_koopman.control.mpc.MPC` (condensed, sparse, cvxpy, ``form="auto"``) of the
lifted linear model, with the state weight C' Q C (C = [I 0] reads x from z) and the same as
terminal weight, wrapped by :class:`LiftedForm`, which lifts the state and the reference and
maps the plan back. The QP is in the inputs only; the lifted dimension enters only matrices
worked out once (the prediction matrices) and the lift of each state, so its size, and nearly
its time per step, do not grow with the basis.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mpc_koopman.control.mpc.controller import MPC
from mpc_koopman.control.mpc.formulation import Formulation
from mpc_koopman.core.validation import as_array
from mpc_koopman.models.lifted import LiftedModel
from solvers import Status

__all__ = ["LiftedMPC", "LiftedForm"]


class LiftedForm(Formulation):
    """A linear formulation ``inner`` of the lifted problem (in z = lift(x), nz) seen in the
    physical state (nx,): the state and the reference lifted on the way in, the planned
    states' first nx entries on the way out; everything else is ``inner``'s."""

    name = "lifted"

    def __init__(self, inner: Formulation, lift: Any, nx: int) -> None:
        super().__init__(inner.problem, inner.backend)
        self.inner, self.lift, self.nx = inner, lift, nx

    def set_reference(self, x_ref: np.ndarray, u_ss: np.ndarray) -> None:
        self.inner.set_reference(self.lift(x_ref), u_ss)

    def update(self, x: np.ndarray, u_prev: Any = None, rate0: Any = None) -> None:
        self.inner.update(self.lift(x), u_prev, rate0)

    def solve(self) -> tuple[Status, int]:
        return self.inner.solve()

    def first_input(self) -> np.ndarray:
        return self.inner.first_input()

    def plan(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        U, Z, S = self.inner.plan()
        return U, Z[:, : self.nx], S

    def shift(self) -> np.ndarray | None:
        return self.inner.shift()

    def forget(self) -> None:
        self.inner.forget()

    def reset(self) -> None:
        self.inner.reset()

    def spawn(self) -> LiftedForm:
        return LiftedForm(self.inner.spawn(), self.lift, self.nx)


class LiftedMPC(MPC):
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
        Of :class:`~mpc_koopman.control.mpc.MPC` (``solver``, ``form``, ``soft_state``,
        ``time_budget``, ...); ``fallback`` (with ``control(x, x_ref)`` on physical
        states) defaults to none: the steady input of the lifted model at the reference, in
        the box (an LQR on the lifted model may not exist).

    Attributes
    ----------
    model : LiftedModel
    linear : LinearModel
        The lifted linear model the QP is built on (nz states).
    mpc : LiftedMPC
        This controller (its ``status``, plans and counters), as the wrapper had it.
    """

    def __init__(self, model: LiftedModel, Q: Any, R: Any, horizon: int, u_min: Any,
                 u_max: Any, x_min: Any = None, x_max: Any = None, **options: Any) -> None:
        if not isinstance(model, LiftedModel):
            raise TypeError(f"model must be a LiftedModel, got {type(model).__name__}")
        nx, nz = model.nx, model.nz
        Q = as_array(Q, "Q", shape=(nx, nx))
        C = np.hstack([np.eye(nx), np.zeros((nx, nz - nx))])
        Qz = C.T @ Q @ C
        bounds: dict[str, Any] = {}
        for name, b, fill in (("x_min", x_min, -np.inf), ("x_max", x_max, np.inf)):
            if b is not None:
                full = np.full(nz, fill)
                full[:nx] = np.broadcast_to(as_array(b, name, finite=False), (nx,))
                bounds[name] = full
        self.lifted, self.linear = model, model.linear()
        super().__init__(self.linear, Qz, R, horizon, u_min, u_max, terminal=Qz, **bounds,
                         **options)
        self.model = model

    def _default_fallback(self) -> Any:
        return None  # (the engine's last resort: the steady input, clipped)

    def _finish(self, formulation: Formulation) -> None:
        self._set_box(self.lifted.nx, self.lifted.nu)
        self._start(LiftedForm(formulation, self.lifted.lift, self.lifted.nx))

    def _steady_input(self, x_ref: np.ndarray) -> np.ndarray:
        return self.linear.steady_input(self.lifted.lift(x_ref))

    @property
    def mpc(self) -> LiftedMPC:
        """This controller (the lifted MPC was a wrapper of an MPC of this name)."""
        return self
