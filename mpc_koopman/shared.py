"""The shared-control step: the controller proposes u*, the gate arbitrates the user's input.

``SharedController(controller, gate, x_ref).step(x, u_user) -> (u_applied, info)``.

Failure policy (never a NaN to an actuator)
-------------------------------------------
* A non-finite state, a controller that raises a numerical or solver error
  (``ArithmeticError``, :class:`~mpc_koopman.errors.RiccatiError` among them,
  ``LinAlgError``, ``RuntimeError`` such as ``solvers.SolverError``), a non-finite u*, or a
  gate whose output is not finite: the step applies the ``on_failure`` input:
  ``"user"`` (default: the user keeps the controls, clipped to the bounds) or ``"zero"``
  (all actuators off). ``info["fallback"]`` names the reason.
* A non-finite user input (a glitching device) is read as 0 in that dimension;
  ``info["user_fault"]`` is True.
"""

from math import isfinite

import numpy as np

from ._validation import as_vector
from .errors import DimensionError
from .gating import Gate
from .lqr import LQRController

__all__ = ["SharedController", "step_lqr_batch"]

# What a controller may raise at run time and the step survives: numerical failures and
# solver errors (solvers.SolverError is a RuntimeError). Argument errors still propagate.
_NUMERICAL_ERRORS = (ArithmeticError, np.linalg.LinAlgError, RuntimeError)


class SharedController:
    """Shared control of one system: an optimal controller and a gate.

    Parameters
    ----------
    controller : object
        Anything with ``control(x, x_ref) -> u (nu,)`` (``LQRController``, ``MPC``); its
        ``status`` attribute, if any, is reported.
    gate : Gate or callable
        ``gate(u_user, u_opt) -> u_applied``.
    x_ref : array_like, (nx,)
        The reference (goal) state.
    u_min, u_max : array_like, (nu,), optional
        Bounds of the applied input; default the controller's ``u_min``/``u_max`` if it has
        them, else none.
    on_failure : {"user", "zero"}
        What to apply when u* is unavailable (see the module docstring).
    """

    def __init__(self, controller, gate, x_ref, u_min=None, u_max=None, on_failure="user"):
        if not callable(getattr(controller, "control", None)):
            raise TypeError("controller must have a control(x, x_ref) method")
        if not callable(gate):
            raise TypeError("gate must be callable as gate(u_user, u_opt)")
        if on_failure not in ("user", "zero"):
            raise ValueError(f"on_failure must be 'user' or 'zero', got {on_failure!r}")
        self.controller, self.gate, self.on_failure = controller, gate, on_failure
        self.x_ref = as_vector(x_ref, "x_ref")
        self.x_ref.flags.writeable = False  # lets controllers cache what depends on it
        self.u_min = np.asarray(
            getattr(controller, "u_min", -np.inf) if u_min is None else u_min, dtype=float
        )
        self.u_max = np.asarray(
            getattr(controller, "u_max", np.inf) if u_max is None else u_max, dtype=float
        )
        self._apply = gate.apply_list if isinstance(gate, Gate) else _generic_apply(gate)
        self._fast_control = callable(getattr(controller, "control_list", None))
        self._bounds = None  # u_min, u_max as lists of floats, broadcast on the first step

    def step(self, x, u_user):
        """One shared-control step.

        Parameters
        ----------
        x : array_like, (nx,)
            Current state.
        u_user : array_like, (nu,)
            The user's input.

        Returns
        -------
        u_applied : ndarray, (nu,)
            Always finite and within the bounds.
        info : dict
            ``u_opt`` (nu,) or None, ``agree`` bool (nu,) (None when u* is unavailable),
            ``status`` (the controller's), ``fallback`` (None or the reason), ``user_fault``.
        """
        x = np.asarray(x, dtype=float)
        u_user = np.asarray(u_user, dtype=float)
        for name, a in (("x", x), ("u_user", u_user)):
            if a.ndim != 1:
                raise DimensionError(f"{name} must be a vector, got shape {a.shape}")
        u, u_opt, agree, reason, user_fault = self._step(x.tolist(), u_user.tolist())
        info = {
            "u_opt": None if u_opt is None else np.array(u_opt),
            "agree": None if agree is None else np.array(agree),
            "status": getattr(self.controller, "status", None),
            "fallback": reason,
            "user_fault": user_fault,
        }
        return np.array(u), info

    def step_list(self, x, u_user):
        """:meth:`step` on lists of floats, the flying loop's hot path.

        Returns
        -------
        u_applied : list of float, (nu,)
        u_opt : list of float, (nu,), or None when u* is unavailable
        """
        return self._step(x, u_user)[:2]

    def gate_has_array_form(self):
        """Whether the gate's :meth:`~Gate.apply_array` is its rule: a :class:`Gate` that
        changes only ``_rule`` (and ``_rule_array``), not how the signs or the step work."""
        gate = type(self.gate)
        return isinstance(self.gate, Gate) and all(
            getattr(gate, name) is getattr(Gate, name)
            for name in ("apply", "apply_list", "apply_array", "_signs", "_signs_array")
        )

    def lqr_law(self):
        """The step as array arithmetic, when u* is a clipped LQR and the gate a :class:`Gate`:
        ``(u0, K, u_min, u_max, bound_low, bound_high)`` for :func:`step_lqr_batch`, arrays
        (nu,), (nu, nx) and four (nu,); None for any other controller or gate."""
        controller = self.controller
        if type(controller) is not LQRController or not self.gate_has_array_form():
            return None
        u0, K = controller.law(self.x_ref)
        bounds = [np.broadcast_to(b, u0.shape) for b in (self.u_min, self.u_max)]
        return u0, K, controller.u_min, controller.u_max, *bounds

    def _control(self, x):
        """u* (list) for x (list): the controller's ``control_list`` if it has one (the
        clipped LQR), else its ``control`` on arrays."""
        if self._fast_control:
            return self.controller.control_list(x, self.x_ref)
        u = self.controller.control(np.array(x), self.x_ref)
        return np.asarray(u, dtype=float).ravel().tolist()

    def _step(self, x, uu):
        """The step on lists: (u_applied, u_opt, agree, fallback reason, user_fault)."""
        user_fault = not all(map(isfinite, uu))
        if user_fault:
            uu = [v if isfinite(v) else 0.0 for v in uu]
        u_opt = agree = reason = None
        if not all(map(isfinite, x)):
            reason = "non-finite state"
        else:
            try:
                u_opt = self._control(x)
            except _NUMERICAL_ERRORS as exc:
                reason = f"controller failed: {type(exc).__name__}: {exc}"
            else:
                if not all(map(isfinite, u_opt)):
                    reason, u_opt = "controller returned a non-finite input", None
        if reason is None:
            if len(uu) != len(u_opt):
                raise DimensionError(
                    f"u_user must have the controller's input shape ({len(u_opt)},), got "
                    f"({len(uu)},)"
                )
            u, agree = self._apply(uu, u_opt)
            if not all(map(isfinite, u)):  # a custom gate's fault: no NaN goes to an actuator
                reason, agree = "gate returned a non-finite input", None
        if reason is not None:
            u = uu if self.on_failure == "user" else [0.0] * len(uu)
        if self._bounds is None or len(self._bounds[0]) != len(u):
            self._bounds = [
                np.broadcast_to(b, (len(u),)).tolist() for b in (self.u_min, self.u_max)
            ]
        return (
            [min(max(v, lo), hi) for v, lo, hi in zip(u, *self._bounds)],
            u_opt,
            agree,
            reason,
            user_fault,
        )


def step_lqr_batch(x, u_user, law, gates, zero):
    """:meth:`SharedController.step` of k systems at once, each under a clipped LQR law
    (:meth:`SharedController.lqr_law`), as array operations; row i is what the step gives
    system i, up to the order of the sums in K x, with the same failure policy.

    Parameters
    ----------
    x : ndarray, (k, nx)
    u_user : ndarray, (k, nu)
    law : tuple of ndarray
        ``u0`` (k, nu), ``K`` (k, nu, nx), ``u_min``, ``u_max``, ``bound_low``,
        ``bound_high`` (k, nu): the rows' :meth:`~SharedController.lqr_law`.
    gates : list of (Gate, rows)
        Each gate's rule applies to its rows (an index array, or a slice for all).
    zero : ndarray of bool, (k,)
        Rows whose ``on_failure`` is ``"zero"``.

    Returns
    -------
    u_applied : ndarray, (k, nu)
    u_opt : ndarray, (k, nu)
        NaN in the rows where u* is unavailable.
    """
    u0, K, lo, hi, bound_low, bound_high = law
    if not np.isfinite(u_user).all():  # a glitching input reads as 0
        u_user = np.where(np.isfinite(u_user), u_user, 0.0)
    # einsum sums each row's products in the same order whatever the number of rows, so a
    # system's u* does not depend on the others
    u_opt = np.minimum(np.maximum(u0 - np.einsum("kij,kj->ki", K, x), lo), hi)
    if len(gates) == 1:
        u = gates[0][0].apply_array(u_user, u_opt)[0]
    else:
        u = np.empty_like(u_user)
        for gate, rows in gates:
            u[rows] = gate.apply_array(u_user[rows], u_opt[rows])[0]
    # rows whose state and u* are finite (an infinite state can give a finite, clipped u*)
    finite = np.isfinite(x).all(axis=1) & np.isfinite(u_opt).all(axis=1)
    if not (finite.all() and np.isfinite(u).all()):
        # a non-finite state or u*, or a bad gate output: the fallback
        ok = (finite & np.isfinite(u).all(axis=1))[:, None]
        u = np.where(ok, u, np.where(zero[:, None], 0.0, u_user))
        u_opt = np.where(finite[:, None], u_opt, np.nan)  # (a gate's fault keeps u*)
    return np.minimum(np.maximum(u, bound_low), bound_high), u_opt


def _generic_apply(gate):
    """``apply_list`` for a plain callable gate: its output, and the raw sign agreement."""

    def apply(u_user, u_opt):
        u = np.asarray(gate(np.array(u_user), np.array(u_opt)), dtype=float).ravel().tolist()
        return u, [(a > 0) - (a < 0) == (b > 0) - (b < 0) for a, b in zip(u_user, u_opt)]

    return apply
