"""The MPC on a lifted (Korda-Mezic) predictor (:mod:`mpc_koopman.models.lifted`).

``LiftedMPC`` is the MPC engine on that predictor: any linear formulation of
:class:`~mpc_koopman.control.mpc.MPC` (condensed, sparse, cvxpy, ``form="auto"``) of the
lifted linear model, with the state weight C' Q C (C = [I 0] reads x from z) and the same as
terminal weight, wrapped by :class:`LiftedForm`, which lifts the state and the reference and
maps the plan back. The QP is in the inputs only; the lifted dimension enters only matrices
worked out once (the prediction matrices) and the lift of each state, so its size, and nearly
its time per step, do not grow with the basis.

A model with time delays (``LiftedModel.delays`` > 0, :mod:`mpc_koopman.models.delay`)
lifts the embedded state of the last states and inputs: the controller keeps that history
(:class:`~mpc_koopman.models.delay.History`, one per controller: a spawned copy starts with
an empty one, :meth:`reset` empties it), fed each state it is asked about and each input it
returns; the reference is lifted at rest under its steady input.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mpc_koopman.control.mpc.controller import MPC
from mpc_koopman.control.mpc.engine import MPCEngine, batch_systems
from mpc_koopman.control.mpc.formulation import Formulation
from mpc_koopman.core.errors import NumericalError
from mpc_koopman.core.validation import as_array
from mpc_koopman.models.delay import History
from mpc_koopman.models.lifted import LiftedModel
from solvers import Status

__all__ = ["LiftedMPC", "LiftedForm", "Remembering"]


class LiftedForm(Formulation):
    """A linear formulation ``inner`` of the lifted problem (in z = lift(x), nz) seen in the
    physical state (nx,): the state and the reference lifted on the way in, the planned
    states' first nx entries on the way out; everything else is ``inner``'s. With a
    ``history`` (a model with delays) the state lifted is the history's embedded state (the
    caller observes the states and records the inputs) and the reference's is at rest."""

    name = "lifted"

    def __init__(self, inner: Formulation, lift: Any, nx: int,
                 history: History | None = None) -> None:
        super().__init__(inner.problem, inner.backend)
        self.inner, self.lift, self.nx, self.history = inner, lift, nx, history
        self._last: tuple[bytes, np.ndarray] | None = None  # (see lifted_reference)

    def lifted_reference(self, x_ref: np.ndarray) -> np.ndarray:
        """lift(x_ref), kept for the last ``x_ref`` (a float array): the controller's
        steady input and :meth:`set_reference` lift the same reference once."""
        key = x_ref.tobytes()
        if self._last is None or self._last[0] != key:  # (a copy: the lift may be x itself)
            self._last = key, np.array(self.lift(x_ref))
        return self._last[1]

    def set_reference(self, x_ref: np.ndarray, u_ss: np.ndarray) -> None:
        if self.history is not None:
            self.history.rest = u_ss
            x_ref = self.history.at_rest(x_ref, u_ss)
        self.inner.set_reference(self.lifted_reference(x_ref), u_ss)

    def update(self, x: np.ndarray, u_prev: Any = None, rate0: Any = None) -> None:
        state = x if self.history is None else self.history.state()
        self.inner.update(self.lift(state), u_prev, rate0)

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
        if self.history is not None:
            self.history.reset()

    @property
    def updates_exactly(self) -> bool:
        return self.inner.updates_exactly

    def spawn(self) -> LiftedForm:
        history = self.history
        fresh = None if history is None else History(history.k, history.nx, history.nu)
        return LiftedForm(self.inner.spawn(), self.lift, self.nx, fresh)


def rest_input(moved: Any, u0: np.ndarray, steps: int = 8) -> np.ndarray:
    """The input u (nu,) that holds a delayed model at rest, in the least-squares sense:
    ``moved(u)`` (m,) is how far one step under u moves the measured state at rest on the
    reference with u in its history. The history's input is u itself, so u
    is found by Gauss-Newton from ``u0`` (a difference Jacobian; exact in one step for a
    model affine in u), not by solving for u with the history's input held, whose shift
    rows would pull u toward the input held."""
    u = np.array(u0, dtype=float)
    for _ in range(steps):
        r = moved(u)
        h = 1e-6 * np.maximum(1.0, np.abs(u))
        J = np.column_stack([(moved(u + h[i] * e) - r) / h[i]
                             for i, e in enumerate(np.eye(len(u)))])
        if not (np.isfinite(r).all() and np.isfinite(J).all()):
            raise NumericalError(f"the model's step at rest on the reference is not finite "
                                 f"at u = {u}: no steady input")
        du = np.linalg.lstsq(J, -r, rcond=None)[0]
        u = u + du
        if not np.isfinite(u).all() or np.abs(du).max() <= 1e-12 * (1.0 + np.abs(u).max()):
            break
    return u


class Remembering(MPCEngine):
    """An MPC engine whose formulation is a :class:`LiftedForm` with a history (a model
    with delays): :meth:`control` feeds the history each finite state it is asked about
    before the solve and the input it returns after (a refused state leaves it as it was);
    :meth:`applied` puts the input the system received in its place."""

    _heard = False  # the last control call's state joined the history

    def control(self, x: Any, x_ref: Any) -> np.ndarray:
        """As :meth:`MPCEngine.control <mpc_koopman.control.mpc.engine.MPCEngine.control>`;
        with delays the finite state ``x`` joins the history before, the input returned
        after."""
        history = self._history()
        if history is None:
            return super().control(x, x_ref)
        self._set_reference(x_ref)  # first: a trial's first state fills the past at its rest
        state = np.asarray(x, dtype=float)
        seen = state.shape == self._x_shape and bool(np.isfinite(state).all())
        self._heard = False
        if seen:
            history.observe(state)
        u = super().control(x, x_ref)
        if seen:
            history.record(u)
            self._heard = True
        return u

    def applied(self, u: Any) -> None:
        """The input ``u`` (nu,) the system received after the last :meth:`control` (the
        gate's output in shared control): with delays it replaces, in the history, the input
        that call returned; nothing without delays or after a refused state."""
        history = self._history()
        if history is not None and self._heard:
            history.amend(as_array(u, "u", shape=(self._nu,), finite=False))
        self._heard = False

    def applied_batch(self, U: Any, rows: Any = None) -> None:
        """Row j of ``U`` (k, nu) to :meth:`applied` of ``copies[rows[j]]`` (default: of
        ``copies[j]``), the copy that answered it in the last :meth:`control_batch`."""
        U = as_array(U, "U", shape=(None, self._nu), finite=False)
        for i, u in zip(batch_systems(rows, len(U)), U):
            copy = self.copies[i] if i < len(self.copies) else None
            if isinstance(copy, Remembering):
                copy.applied(u)

    def _history(self) -> History | None:
        """This controller's history of states and inputs (None without delays)."""
        form = self.formulation
        return form.history if isinstance(form, LiftedForm) else None


class LiftedMPC(Remembering, MPC):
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
        m = self.lifted
        self._set_box(m.nx, m.nu)
        history = History(m.delays, m.nx, m.nu) if m.delays else None
        self._start(LiftedForm(formulation, m.lift, m.nx, history))

    def _steady_input(self, x_ref: np.ndarray) -> np.ndarray:
        history, form = self._history(), self.formulation
        assert isinstance(form, LiftedForm)  # (_finish)
        if history is None:
            return self.linear.steady_input(form.lifted_reference(x_ref))
        linear, nx = self.linear, self._x_shape[0]

        def moved(u: np.ndarray) -> np.ndarray:  # how far one step moves the measured state
            z = form.lifted_reference(history.at_rest(x_ref, u))  # (not the features: a
            return (linear.A[:nx] @ z + linear.B[:nx] @ u + linear.c[:nx]) - z[:nx]  # fit's)

        return rest_input(moved, np.zeros(self.lifted.nu))

    @property
    def mpc(self) -> LiftedMPC:
        """This controller (the lifted MPC was a wrapper of an MPC of this name)."""
        return self
