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
* The applied input is then clipped to ``[u_min, u_max]``: it is always finite and inside
  the box, whatever finite or non-finite ``x`` and ``u_user`` are given.

Argument checks (programming errors, raised, never a fallback)
--------------------------------------------------------------
At construction, where the number of inputs nu is known from the controller (its
``model.nu``, else the length of its ``u_min``/``u_max``, else of the bounds given): the
bounds must be (nu,) or scalars, without NaN, with ``u_min <= u_max``; a :class:`Gate`'s dead
zones must have nu entries (:meth:`Gate.check_nu`); ``x_ref`` must have the model's nx.
When nothing tells nu, the same checks run on the first step, with the user input's length.
On each step: ``x`` must have the length of ``x_ref`` and ``u_user`` nu entries; a
controller's u* and a gate's output must have shape (nu,)
(:class:`~mpc_koopman.errors.DimensionError`).
"""

from math import isfinite
from numbers import Integral

import numpy as np

from .errors import ArgumentError, DimensionError
from .gating import Gate
from .lqr import LQRController
from .validation import as_array, as_vector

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
        ``gate(u_user, u_opt) -> u_applied``, arrays (nu,).
    x_ref : array_like, (nx,)
        The reference (goal) state, finite.
    u_min, u_max : array_like, (nu,) or float, optional
        Bounds of the applied input (``-inf``/``inf`` for none); default the controller's
        ``u_min``/``u_max`` if it has them, else none.
    on_failure : {"user", "zero"}
        What to apply when u* is unavailable (see the module docstring).

    Raises
    ------
    TypeError
        ``controller`` without ``control``, ``gate`` not callable.
    ArgumentError
        A bad ``on_failure``, NaN or inverted bounds, a non-finite ``x_ref``.
    DimensionError
        Bounds, dead zones of the gate or ``x_ref`` of another length than the controller's
        (the message names the argument, the expected and the found length).
    """

    def __init__(self, controller, gate, x_ref, u_min=None, u_max=None, on_failure="user"):
        if not callable(getattr(controller, "control", None)):
            raise TypeError("controller must have a control(x, x_ref) method")
        if not callable(gate):
            raise TypeError("gate must be callable as gate(u_user, u_opt)")
        if on_failure not in ("user", "zero"):
            raise ArgumentError(f"on_failure must be 'user' or 'zero', got {on_failure!r}")
        self.controller, self.gate, self.on_failure = controller, gate, on_failure
        self.x_ref = as_vector(x_ref, "x_ref")
        self.x_ref.flags.writeable = False  # lets controllers cache what depends on it
        nx, nu = _controller_shape(controller)
        if nx is not None and len(self.x_ref) != nx:
            raise DimensionError(
                f"x_ref must have shape ({nx},), the controller's state, got {self.x_ref.shape}"
            )
        bounds = []
        for name, given in (("u_min", u_min), ("u_max", u_max)):
            default = -np.inf if name == "u_min" else np.inf
            b = getattr(controller, name, default) if given is None else given
            b = as_array(b, name, finite=False)
            if b.ndim > 1:
                raise DimensionError(f"{name} must be a vector (nu,) or a scalar, got {b.shape}")
            if nu is None and b.ndim == 1:
                nu = len(b)
            bounds.append(b)
        self.u_min, self.u_max = bounds
        self._apply = gate.apply_list if isinstance(gate, Gate) else _generic_apply(gate)
        self._fast_control = callable(getattr(controller, "control_list", None))
        self._nx = len(self.x_ref)
        self._nu = self._bounds = None  # nu, and u_min, u_max as lists of floats
        if nu is not None:
            self._set_nu(nu)
        else:  # scalar bounds; nu comes with the first step
            _check_box(self.u_min, self.u_max)

    def _set_nu(self, nu):
        """Check the bounds and the gate against ``nu`` inputs; keep the bounds as lists."""
        self.u_min = as_vector(self.u_min, "u_min", nu, finite=False)
        self.u_max = as_vector(self.u_max, "u_max", nu, finite=False)
        _check_box(self.u_min, self.u_max)
        if isinstance(self.gate, Gate):
            self.gate.check_nu(nu)
        self._bounds = (self.u_min.tolist(), self.u_max.tolist())
        self._nu = nu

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

        Raises
        ------
        ArgumentError, DimensionError
            Non-numeric ``x`` or ``u_user``, or of the wrong shape; a u* or gate output of
            another shape than (nu,). (Non-finite values are not errors: see the module
            docstring.)
        """
        try:
            x = np.asarray(x, dtype=float)
            u_user = np.asarray(u_user, dtype=float)
        except (TypeError, ValueError, OverflowError):  # name the culprit
            x = as_array(x, "x", finite=False)
            u_user = as_array(u_user, "u_user", finite=False)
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
        return u0, K, controller.u_min, controller.u_max, self.u_min, self.u_max

    def _control(self, x):
        """u* (list) for x (list): the controller's ``control_list`` if it has one (the
        clipped LQR), else its ``control`` on arrays."""
        if self._fast_control:
            return self.controller.control_list(x, self.x_ref)
        u = self.controller.control(np.array(x), self.x_ref)
        return np.asarray(u, dtype=float).ravel().tolist()

    def _step(self, x, uu):
        """The step on lists: (u_applied, u_opt, agree, fallback reason, user_fault)."""
        nu = self._nu
        if len(uu) != nu:
            if nu is not None:
                raise DimensionError(
                    f"u_user must have the controller's input shape ({nu},), got ({len(uu)},)"
                )
            self._set_nu(len(uu))  # nothing told nu before the first step
            nu = self._nu
        if len(x) != self._nx:
            raise DimensionError(f"x must have shape ({self._nx},) as x_ref, got ({len(x)},)")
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
                if len(u_opt) != nu:
                    raise DimensionError(
                        f"the controller returned u* of shape ({len(u_opt)},), expected ({nu},)"
                    )
                if not all(map(isfinite, u_opt)):
                    reason, u_opt = "controller returned a non-finite input", None
        if reason is None:
            u, agree = self._apply(uu, u_opt)
            if len(u) != nu:
                raise DimensionError(f"the gate returned shape ({len(u)},), expected ({nu},)")
            if not all(map(isfinite, u)):  # a custom gate's fault: no NaN goes to an actuator
                reason, agree = "gate returned a non-finite input", None
        if reason is not None:
            u = uu if self.on_failure == "user" else [0.0] * nu
        lo, hi = self._bounds
        return [min(max(v, l), h) for v, l, h in zip(u, lo, hi)], u_opt, agree, reason, user_fault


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


def _controller_shape(controller):
    """(nx, nu) of a controller as far as it tells them (its ``model``), else None each."""
    model = getattr(controller, "model", None)
    nx, nu = getattr(model, "nx", None), getattr(model, "nu", None)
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


def _generic_apply(gate):
    """``apply_list`` for a plain callable gate: its output, and the raw sign agreement.

    The output must be numeric of shape (nu,) (``ArgumentError``/``DimensionError``)."""

    def apply(u_user, u_opt):
        out = gate(np.array(u_user), np.array(u_opt))
        try:
            u = np.asarray(out, dtype=float)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ArgumentError(
                f"the gate must return a numeric array (nu,), got {type(out).__name__}"
            ) from exc
        if u.shape != (len(u_user),):
            raise DimensionError(f"the gate returned shape {u.shape}, expected ({len(u_user)},)")
        return u.tolist(), [(a > 0) - (a < 0) == (b > 0) - (b < 0) for a, b in zip(u_user, u_opt)]

    return apply
