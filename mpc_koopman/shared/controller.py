"""The shared-control step: the controller proposes u*, the gate arbitrates the user's input.

``SharedController(controller, gate, x_ref)``: ``.step(x, u_user)`` for one system,
``.step_batch(X, U_user)`` for k systems, one per row. Both are the same two halves, which
the rollout engine also applies to the trials it flies at once: :func:`propose` (u* for k
states) and :func:`arbitrate` (the gate and the failure policy on k rows).

A controller follows :mod:`~mpc_koopman.control.protocol`: it needs only ``control(x, x_ref)
-> u (nu,)`` (a :class:`~mpc_koopman.control.protocol.Controls`); each further part it offers
is used, checked once against the part's protocol. A
:class:`~mpc_koopman.control.protocol.BatchController` answers a batch in one call
(:func:`control_batch` loops over the rows of one that does not); an
:class:`~mpc_koopman.control.protocol.AffineController` (u* a clipped affine function of the
state, ``affine_law(x_ref)``, an :class:`~mpc_koopman.control.lqr.AffineLaw`) gives u* by its
law, in one step as in the rollout engine, which stacks the laws of many trials; its status
is the law's (:func:`~mpc_koopman.control.lqr.law_status`). Any other controller's
``status`` is reported when it has one (:class:`~mpc_koopman.control.protocol.HasStatus`).
The gate's decision of the last :meth:`SharedController.step` is
:attr:`SharedController.decision`, the gate's own (:meth:`Gate.explain
<mpc_koopman.shared.gates.Gate.explain>`).

Failure policy (never a NaN to an actuator)
-------------------------------------------
* A non-finite state, a numerical error of the controller (one of
  :data:`~mpc_koopman.core.errors.NUMERICAL_ERRORS`; in a batch it fails every row), a non-finite
  u*, or a non-finite gate output: the ``on_failure`` input is applied, ``"user"`` (the
  user's input) or ``"zero"`` (all actuators off), and ``info["fallback"]`` names the reason.
  Any other exception of the controller is a programming error and propagates.
* A non-finite user input (a glitching device) reads as 0; ``info["user_fault"]`` is True.
* The applied input is clipped to ``[u_min, u_max]``: always finite and inside the box.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from numbers import Integral
from typing import Any

import numpy as np

from mpc_koopman.control.lqr import law_status
from mpc_koopman.control.protocol import (
    AffineController,
    BatchInformed,
    Boxed,
    Controls,
    HasModel,
    HasStatus,
    Informed,
    batch_applied,
    batch_control,
)
from mpc_koopman.core.errors import NUMERICAL_ERRORS, ArgumentError, DimensionError
from mpc_koopman.core.validation import all_finite, as_array, as_vector
from mpc_koopman.shared.gates import Gate, explain_by_value
from mpc_koopman.shared.safety import StateGate
from solvers import Status

__all__ = ["SharedController", "control_batch", "propose", "arbitrate"]

_BAD_U_OPT, _BAD_GATE = "the controller returned u* of shape", "the gate returned shape"


class SharedController:
    """Shared control: an optimal controller and a gate.

    Parameters
    ----------
    controller : Controller or object
        A :class:`~mpc_koopman.control.protocol.Controller` (``LQRController``, ``MPC``, ...),
        or any object with ``control(x, x_ref) -> u (nu,)`` (see the module docstring).
    gate : Gate or callable
        A :class:`Gate`, or a plain ``gate(u_user, u_opt) -> u_applied`` on vectors (nu,),
        called once per system (its agreement: that of the raw signs).
    x_ref : array_like, (nx,)
        The reference (goal) state, finite.
    u_min, u_max : array_like, (nu,) or float, optional
        Bounds of the applied input (``-inf``/``inf`` for none); default the controller's.
    on_failure : {"user", "zero"}
        What to apply when u* is unavailable.
    safe_set : (H, h), optional
        The safe set ``H x <= h`` of a gate that needs one (a
        :class:`~mpc_koopman.shared.safety.StateGate` not yet bound): the gate is bound to it, to
        the controller's ``model`` and to the bounds of the applied input.

    Raises
    ------
    TypeError
        ``controller`` without ``control``, ``gate`` not callable.
    ArgumentError
        A bad ``on_failure``, NaN or inverted bounds, a non-finite ``x_ref``.
    DimensionError
        Bounds, the gate's dead zones or ``x_ref`` of another length than the controller's
        nu and nx (its ``model``'s, else the length of its bounds; when nothing tells nu, the
        checks run on the first step).

    Attributes
    ----------
    decision : tuple of str (nu,) or None
        What the gate did with each input in the last :meth:`step` (one of
        :data:`~mpc_koopman.shared.gates.DECISIONS`); None before the first step, after a
        :meth:`step_batch`, or when the gate's output was not applied (a fallback).
    """

    def __init__(self, controller: Controls, gate: Any, x_ref: Any,
                 u_min: Any = None, u_max: Any = None, on_failure: str = "user",
                 safe_set: tuple[Any, Any] | None = None) -> None:
        if not isinstance(controller, Controls):
            raise TypeError("controller must have a control(x, x_ref) method")
        if not callable(gate):
            raise TypeError("gate must be callable as gate(u_user, u_opt)")
        if on_failure not in ("user", "zero"):
            raise ArgumentError(f"on_failure must be 'user' or 'zero', got {on_failure!r}")
        self.controller, self.gate, self.on_failure = controller, gate, on_failure
        self._decide = self._decision = None
        self._zero = on_failure == "zero"
        self.x_ref = as_vector(x_ref, "x_ref")
        self.x_ref.flags.writeable = False  # lets controllers cache what depends on it
        nx, nu = _controller_shape(controller)
        if nx is not None and len(self.x_ref) != nx:
            raise DimensionError(
                f"x_ref must have shape ({nx},), the controller's state, got {self.x_ref.shape}"
            )
        bounds = []
        box = ((controller.u_min, controller.u_max) if isinstance(controller, Boxed)
               else (-np.inf, np.inf))
        for name, given, default in (("u_min", u_min, box[0]), ("u_max", u_max, box[1])):
            b = as_array(default if given is None else given, name, finite=False)
            if b.ndim > 1:
                raise DimensionError(f"{name} must be a vector (nu,) or a scalar, got {b.shape}")
            if nu is None and b.ndim == 1:
                nu = len(b)
            bounds.append(b)
        self.u_min, self.u_max = bounds
        self._nu = None
        if nu is not None:
            self._set_nu(nu)
        else:  # scalar bounds; nu comes with the first step
            _check_box(self.u_min, self.u_max)
        if isinstance(gate, StateGate) and not gate.bound:
            if safe_set is None or not isinstance(controller, HasModel) or nu is None:
                raise ArgumentError(f"the {gate.name} gate needs a safe_set and a controller "
                                    "with a model")
            self.gate = gate.bind(controller.model, safe_set, self.u_min, self.u_max)

    @property
    def controller(self) -> Any:
        """The controller (settable: its optional parts are checked again)."""
        return self._controller

    @controller.setter
    def controller(self, controller: Any) -> None:
        self._controller = controller
        self._affine = isinstance(controller, AffineController)
        self._reports = isinstance(controller, HasStatus)
        self._informed = isinstance(controller, Informed)
        self._batch_informed = isinstance(controller, BatchInformed)

    @property
    def decision(self) -> tuple[str, ...] | None:
        """What the gate did with each input in the last :meth:`step` (class docstring)."""
        if self._decide is not None:
            decisions, used = self._decide()
            self._decide = None
            if used is None or used[0]:
                self._decision = tuple(decisions[0].tolist())
        return self._decision

    def _set_nu(self, nu):
        """Check the bounds and the gate against ``nu`` inputs; keep the bounds as (nu,)."""
        self.u_min = as_vector(self.u_min, "u_min", nu, finite=False)
        self.u_max = as_vector(self.u_max, "u_max", nu, finite=False)
        _check_box(self.u_min, self.u_max)
        if isinstance(self.gate, Gate):
            self.gate.check_nu(nu)
        self._nu = nu
        # rows: one system's, unbroadcast
        self._box: tuple[np.ndarray, np.ndarray] = (self.u_min[None], self.u_max[None])

    def step(self, x: Any, u_user: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """One step of one system, ``x`` (nx,), ``u_user`` (nu,): ``(u_applied, info)``.

        ``u_applied`` (nu,) is finite and within the bounds. ``info``: ``u_opt`` (nu,) or
        None, ``agree`` bool (nu,) (None when the gate's output was not applied), ``status``
        (the controller's; ``Status.NON_FINITE`` for a non-finite state or u*,
        ``Status.ERROR`` for a numerical error), ``fallback`` (None or the reason),
        ``user_fault``.

        Raises ArgumentError or DimensionError for an ``x`` or ``u_user`` not numeric or of
        the wrong shape, a u* or gate output not (nu,); non-finite values are not errors.
        """
        x, u = self._inputs(x, u_user, ("x", "u_user"), 1)
        X, U_user = x[None], u[None]
        if not self._affine:
            U_opt, ok, error = propose(self._control_one, X, self._nu)
            status = self._controller.status if self._reports else None
        else:  # the fleet's path: the law, which takes any state
            law = self._controller.affine_law(self.x_ref)
            U_opt, raw, finite = law.apply(X)
            ok = error = None
            if not finite:  # (raw is finite iff the state is and nothing overflowed)
                U_opt, ok, error = propose(law, X, self._nu, finite_only=False)
            status = law_status(U_opt, raw)
        U, agree, used, fault, self._decide = arbitrate(self.gate, U_user, U_opt, ok, self._zero,
                                                        *self._box, X=X, explain=True)
        if self._informed and not self._affine:
            self._controller.applied(U[0])
        self._decision = None
        u_opt, agree, reason = U_opt[0], agree[0], None
        if used is not None:
            ((reason, status),) = _failures(X, U_opt, used, error, status)
            u_opt, agree = (u_opt if np.isfinite(u_opt).all() else None), None
        return U[0], {"u_opt": u_opt, "agree": agree, "status": status, "fallback": reason,
                      "user_fault": fault is not None}

    def step_batch(self, X: Any, U_user: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """The step of k systems, ``X`` (k, nx), ``U_user`` (k, nu): row i as :meth:`step`
        steps system i, through the controller's :func:`control_batch`.

        Returns ``U_applied`` (k, nu) and ``info``: ``u_opt`` (k, nu), NaN where there is no
        u*; ``agree`` bool (k, nu), False where the gate's output was not applied; ``status``
        (where u* was used, the controller's after the batch) and ``fallback``, lists of k;
        ``user_fault`` bool (k,). Raises as :meth:`step`, for matrices with as many rows.
        """
        X, U_user = self._inputs(X, U_user, ("X", "U_user"), 2)
        # (the controller is asked about the finite rows only: it is told which systems)
        finite = np.isfinite(X).all(axis=1)
        rows = None if finite.all() else np.flatnonzero(finite)
        control = partial(control_batch, self.controller, x_ref=self.x_ref, rows=rows)
        U_opt, ok, error = propose(control, X, self._nu)
        U, agree, used, fault = arbitrate(self.gate, U_user, U_opt, ok, self._zero, *self._box,
                                          X=X)
        if self._batch_informed:
            batch_applied(self._controller, U[finite], rows)
        self._decide = self._decision = None
        status = self._controller.status if self._reports else None
        if used is None:
            failures = [(None, status)] * len(X)
        else:
            failures = _failures(X, U_opt, used, error, status)
        return U, {"u_opt": U_opt, "agree": agree, "status": [st for _, st in failures],
                   "fallback": [reason for reason, _ in failures],
                   "user_fault": np.zeros(len(X), dtype=bool) if fault is None else fault}

    def _inputs(self, x, u, names, ndim):
        """``x``, ``u`` as float arrays of ``ndim`` dimensions, of widths nx and nu."""
        try:
            x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        except (TypeError, ValueError, OverflowError):  # name the culprit
            x, u = (as_array(a, name, finite=False) for a, name in zip((x, u), names))
        if x.ndim != ndim or u.ndim != ndim:
            name, a = (names[0], x) if x.ndim != ndim else (names[1], u)
            raise DimensionError(f"{name} must be {ndim}-dimensional, got shape {a.shape}")
        if self._nu is None:  # nothing told nu before the first step
            self._set_nu(u.shape[-1])
        if (u.shape[-1] != self._nu or x.shape[-1] != len(self.x_ref)
                or x.shape[:-1] != u.shape[:-1]):
            self._shape_error(x, u, names, ndim)
        return x, u

    def _shape_error(self, x, u, names, ndim):
        """Raise the DimensionError that says which of ``x``, ``u`` has the wrong shape."""
        form = "({},)" if ndim == 1 else "(k, {})"
        if u.shape[-1] != self._nu:
            raise DimensionError(f"{names[1]} must have the controller's input shape "
                                 f"{form.format(self._nu)}, got {u.shape}")
        if x.shape[-1] != len(self.x_ref):
            raise DimensionError(f"{names[0]} must have shape {form.format(len(self.x_ref))} "
                                 f"as x_ref, got {x.shape}")
        raise DimensionError(f"{names[0]} and {names[1]} must have as many rows, got "
                             f"{x.shape} and {u.shape}")

    def _control_one(self, X):
        """u* (1, nu): the controller's ``control`` for the one state in ``X`` (1, nx)."""
        return np.asarray(self.controller.control(X[0], self.x_ref), dtype=float)[None]


def _failures(X, U_opt, used, error, status):
    """Per row of a step that fell back somewhere: ``(reason or None, status)``."""
    return [
        (None, status) if gated
        else ("non-finite state", Status.NON_FINITE) if not state_ok
        else (f"controller failed: {error}", Status.ERROR) if error is not None
        else ("controller returned a non-finite input", Status.NON_FINITE) if not opt_ok
        else ("gate returned a non-finite input", status)
        for state_ok, opt_ok, gated in zip(np.isfinite(X).all(axis=1).tolist(),
                                           np.isfinite(U_opt).all(axis=1).tolist(),
                                           used.tolist())
    ]


def control_batch(controller: Controls, X: np.ndarray, x_ref: np.ndarray,
                  rows: Any = None) -> np.ndarray:
    """u* (k, nu) of ``controller`` for the k >= 1 states ``X`` (k, nx) of the systems
    ``rows`` (default 0..k-1): :func:`~mpc_koopman.control.protocol.batch_control`."""
    return batch_control(controller, X, x_ref, rows)


def propose(control: Callable[[np.ndarray], Any], X: np.ndarray, nu: Any, *,
            finite_only: bool = True) -> tuple[np.ndarray, np.ndarray | None, str | None]:
    """u* for the k states ``X`` (k, nx): the failure policy's first half.

    ``control(X) -> U (j, nu)`` is called once, with the rows of finite states (not at all
    when there are none), or with every row when ``finite_only`` is False (a stack of
    :class:`~mpc_koopman.control.lqr.AffineLaw` rows, which takes any state).

    Returns
    -------
    U_opt : ndarray, (k, nu)
        NaN in the rows without u*: a non-finite state or u*, or every row when ``control``
        raised a numerical error.
    ok : ndarray of bool, (k,), or None
        The rows with u* (None: all).
    error : str or None
        That error, ``"TypeName: message"``.

    Raises DimensionError when ``control`` returns another shape than (j, nu).
    """
    k = len(X)
    finite = None if all_finite(X) else np.isfinite(X).all(axis=1)
    try:
        if finite is None or not finite_only:
            U_opt = _checked(control(X), k, nu, _BAD_U_OPT)
        else:
            U_opt = np.full((k, nu), np.nan)
            if finite.any():
                n = np.count_nonzero(finite)
                U_opt[finite] = _checked(control(X[finite]), n, nu, _BAD_U_OPT)
    except NUMERICAL_ERRORS as exc:
        return np.full((k, nu), np.nan), np.zeros(k, dtype=bool), f"{type(exc).__name__}: {exc}"
    if finite is None and all_finite(U_opt):
        return U_opt, None, None
    ok = np.isfinite(U_opt).all(axis=1) & (True if finite is None else finite)
    if ok.all():  # (the sum of finite values overflowed)
        return U_opt, None, None
    return np.where(ok[:, None], U_opt, np.nan), ok, None


def arbitrate(gate: Any, U_user: Any, U_opt: Any, ok: Any, zero: Any, low: Any, high: Any,
              X: Any = None, *, explain: bool = False) -> tuple[Any, ...]:
    """The gate and the failure policy on k rows: the second half.

    ``gate`` is a :class:`Gate` (one :meth:`~Gate.apply` for all rows) or a plain
    ``gate(u_user, u_opt) -> (nu,)`` (called row by row; agreement of the raw signs).
    ``U_user`` (k, nu): a non-finite entry reads as 0. ``U_opt``, ``ok``: as :func:`propose`
    returns them (the gate gets 0 for a missing u*; its output there is not used). ``zero``,
    bool or (k,): where the fallback is all actuators off (else the user's input). ``low``,
    ``high`` (nu,) or (k, nu): the bounds of the applied input. ``X`` (k, nx): the states,
    for a gate that needs them (``gate.needs_state``, a
    :class:`~mpc_koopman.shared.safety.StateGate`; a missing state's row is 0 for it, and its
    output there is not used). ``explain``: also
    return the gate's decisions, worked out only when asked for (see below).

    Returns
    -------
    U : ndarray, (k, nu)
        The applied inputs, finite and within the bounds.
    agree : ndarray of bool, (k, nu)
        False where the gate's output was not applied.
    used, fault : ndarray of bool, (k,), or None
        The rows where the gate's output was applied (None: all), the rows with a non-finite
        user input (None: none).
    decide : callable, with ``explain`` only
        ``decide() -> (decisions, used)``: the gate's decisions, str (k, nu) (its
        :meth:`~mpc_koopman.shared.gates.Gate.explain`; a plain gate's read from its output),
        and ``used`` as above (where a row's decisions were not applied).

    Raises
    ------
    DimensionError, ArgumentError
        The gate's output is not (k, nu), or (a plain gate's) not numeric.
    """
    fault = None
    if not all_finite(U_user):
        finite = np.isfinite(U_user)
        if not finite.all():
            fault = ~finite.all(axis=1)
            U_user = np.where(finite, U_user, 0.0)
    if ok is not None:
        U_opt = np.where(ok[:, None], U_opt, 0.0)
    is_gate = Gate in type(gate).__mro__
    if is_gate and gate.needs_state:
        U, agree = gate.apply(U_user, U_opt, np.where(np.isfinite(X), X, 0.0))
    else:
        apply = gate.apply if is_gate else partial(_apply_each, gate)
        U, agree = apply(U_user, U_opt)
    if type(U) is not np.ndarray or U.dtype != float or U.shape != U_user.shape:
        U = _checked(U, U_user.shape[0], U_user.shape[1], _BAD_GATE)
    gated, gate_agree, used = U, agree, ok
    if all_finite(U):
        if ok is None:  # (the common case: nothing falls back)
            U = np.minimum(np.maximum(U, low), high)
            if not explain:
                return U, agree, None, fault
            return U, agree, None, fault, partial(
                _decisions, gate, is_gate, U_user.copy(), U_opt, gate_agree, gated, None)
    else:
        used = np.isfinite(U).all(axis=1) & (True if ok is None else ok)
    if not used.all():
        U = np.where(used[:, None], U, np.where(np.reshape(zero, (-1, 1)), 0.0, U_user))
        agree = agree & used[:, None]
    else:
        used = None
    U = np.minimum(np.maximum(U, low), high)
    if not explain:
        return U, agree, used, fault
    return U, agree, used, fault, partial(_decisions, gate, is_gate, U_user.copy(), U_opt,
                                          gate_agree, gated, used)


def _decisions(gate: Any, is_gate: bool, U_user: np.ndarray, U_opt: np.ndarray,
               agree: np.ndarray, U: np.ndarray, used: np.ndarray | None
               ) -> tuple[np.ndarray, np.ndarray | None]:
    """``(decisions (k, nu), used)`` of :func:`arbitrate`'s ``decide``: the gate's own
    (:meth:`Gate.explain`), a plain gate's read from its output."""
    if is_gate:
        return gate.explain(U_user, U_opt, agree, U), used
    return explain_by_value(U_user, U_opt, U), used


def _checked(U, k, nu, what):
    """``U`` as a float array (k, nu), or a DimensionError: ``what`` and its shape per row."""
    U = np.asarray(U, dtype=float)
    if U.shape != (k, nu):
        shape = U.shape[1:] if U.shape[:1] == (k,) else U.shape
        raise DimensionError(f"{what} {shape}, expected ({nu},)")
    return U


def _apply_each(gate, U_user, U_opt):
    """:meth:`Gate.apply` of a plain gate: its output row by row (fresh vectors in), and
    the agreement of the raw signs."""
    rows = []
    for u_user, u_opt in zip(U_user.copy(), U_opt.copy()):
        out = gate(u_user, u_opt)
        try:
            rows.append(np.asarray(out, dtype=float))
        except (TypeError, ValueError, OverflowError) as exc:
            raise ArgumentError(
                f"the gate must return a numeric array (nu,), got {type(out).__name__}"
            ) from exc
    return np.stack(rows), np.sign(U_user) == np.sign(U_opt)


def _controller_shape(controller):
    """(nx, nu) of a controller as far as it tells them (its ``model``), else None each."""
    model = controller.model if isinstance(controller, HasModel) else None
    # (a model with delays: the state the controller is given is the measured one)
    nx = getattr(model, "measured_nx", getattr(model, "nx", None))
    nu = getattr(model, "nu", None)
    return tuple(int(n) if isinstance(n, Integral) else None for n in (nx, nu))


def _check_box(u_min, u_max):
    """Bounds of the applied input (broadcastable arrays): no NaN, u_min <= u_max, and a
    finite value can lie between them (u_min < inf, u_max > -inf)."""
    for name, b in (("u_min", u_min), ("u_max", u_max)):
        if np.isnan(b).any():
            raise ArgumentError(f"{name} must not contain NaN, got {b}")
    if np.any(u_min > u_max):
        raise ArgumentError(f"u_min must be <= u_max, got {u_min} and {u_max}")
    if np.any(u_min == np.inf) or np.any(u_max == -np.inf):
        raise ArgumentError(f"the box [u_min, u_max] holds no finite input: {u_min}, {u_max}")
