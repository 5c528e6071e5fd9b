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

import math

import numpy as np

from ._validation import as_vector
from .errors import DimensionError
from .gating import Gate

__all__ = ["SharedController"]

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
        self._apply = gate.apply if isinstance(gate, Gate) else _generic_apply(gate)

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
        user_fault = not _finite(u_user)
        if user_fault:
            u_user = np.where(np.isfinite(u_user), u_user, 0.0)
        u_opt, reason = None, None
        if not _finite(x):
            reason = "non-finite state"
        else:
            try:
                u_opt = np.asarray(self.controller.control(x, self.x_ref), dtype=float)
            except _NUMERICAL_ERRORS as exc:
                reason = f"controller failed: {type(exc).__name__}: {exc}"
            else:
                if not _finite(u_opt):
                    reason, u_opt = "controller returned a non-finite input", None
        if reason is None:
            if u_user.shape != u_opt.shape:
                raise DimensionError(
                    f"u_user must have the controller's input shape {u_opt.shape}, got "
                    f"{u_user.shape}"
                )
            u, agree = self._apply(u_user, u_opt)
            if not _finite(u):  # a custom gate's fault: no NaN goes to an actuator
                reason, agree = "gate returned a non-finite input", None
        if reason is not None:
            u = u_user if self.on_failure == "user" else np.zeros_like(u_user)
            agree = None
        u = np.minimum(np.maximum(u, self.u_min), self.u_max)
        info = {
            "u_opt": u_opt,
            "agree": agree,
            "status": getattr(self.controller, "status", None),
            "fallback": reason,
            "user_fault": user_fault,
        }
        return u, info


def _finite(a):
    """All entries finite; for the few entries of a state or input, Python's test on a list
    is faster than numpy's isfinite + all."""
    return all(map(math.isfinite, a.ravel().tolist()))


def _generic_apply(gate):
    """``apply`` for a plain callable gate: its output, and the raw sign agreement."""

    def apply(u_user, u_opt):
        return np.asarray(gate(u_user, u_opt), dtype=float), np.sign(u_user) == np.sign(u_opt)

    return apply
