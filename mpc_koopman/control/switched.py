"""The controller of a switched model: one controller per mode, the gains switched by the
state's mode (:class:`~mpc_koopman.models.switched.SwitchedModel`).

Each mode's controller is built on that mode's linear model with the task's weights on the
dynamic entries (``Q[d, d]``; the mode indicators are not regulated): the clipped LQR, or
the constrained MPC with a horizon. At every step the state's mode (the model's rule) picks
the controller, which gets the dynamic entries of the state and of the reference. A lander
so flies with its flight model's steady thrust in the air and with its contact model's
(engine off) on the pad.

Two choices per mode, of the task (a task file's ``[modes]`` ``offsets`` and ``inputs``,
:func:`mode_options`): a mode's reference may be the given one shifted (a lander's flight
mode aiming below the pad, so that its descent does not end in a hover above it, which
never makes the contact that switches the mode), and a mode may hold a fixed input instead
of its controller's (the engines cut once a leg touches, where the contact model, fitted on
what the pilots' data hold there, may not know rest).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mpc_koopman.control.lqr import LQRController
from mpc_koopman.control.mpc import MPC
from mpc_koopman.control.mpc.engine import batch_systems
from mpc_koopman.control.protocol import batch_control
from mpc_koopman.core.errors import ArgumentError, DimensionError
from mpc_koopman.core.validation import as_array
from mpc_koopman.models.switched import SwitchedModel
from solvers import Status

__all__ = ["SwitchedController", "PER_MODE", "mode_options"]

#: The controllers a mode can have.
PER_MODE = ("lqr", "mpc")


class SwitchedController:
    """One controller per mode of a :class:`SwitchedModel` (module docstring).

    Parameters
    ----------
    model : SwitchedModel
    Q : array_like, (nx, nx)
        The whole state's weight; its block on the dynamic entries is used.
    R : array_like, (nu, nu)
    u_min, u_max : array_like, (nu,)
        The input box.
    per_mode : {"lqr", "mpc"}
        Each mode's controller.
    horizon : int, optional
        The MPC's plan (``per_mode="mpc"``).
    offsets : array_like, (2, nx), optional
        Each mode's shift of the reference: mode m regulates to ``x_ref + offsets[m]``
        (default 0).
    inputs : sequence of two (array_like (nu,) or None), optional
        A mode's fixed input, inside the box, flown instead of its controller's (None: the
        controller's; the default for both).
    **options
        Further keywords of :class:`~mpc_koopman.control.mpc.MPC`.

    Attributes
    ----------
    controllers : tuple
        Mode 0's and mode 1's.
    offsets : ndarray, (2, nx)
        Each mode's shift of the reference.
    inputs : tuple of two (ndarray (nu,) or None)
        Each mode's fixed input (read-only), None where its controller flies.
    status : Status or None
        The last step's (of the mode flown; of the last mode of a batch).
    mode : int or None
        The last step's mode (of one state).

    Raises
    ------
    TypeError
        ``model`` is not a SwitchedModel.
    ArgumentError
        An unknown ``per_mode``, an MPC without a horizon, and what the modes' controllers
        refuse (an unstabilisable mode is named).
    """

    def __init__(self, model: SwitchedModel, Q: ArrayLike, R: ArrayLike, u_min: ArrayLike,
                 u_max: ArrayLike, per_mode: str = "lqr", horizon: int | None = None,
                 offsets: ArrayLike | None = None,
                 inputs: tuple[ArrayLike | None, ArrayLike | None] | None = None,
                 **options: Any) -> None:
        if not isinstance(model, SwitchedModel):
            raise TypeError(f"model must be a SwitchedModel, got {type(model).__name__}")
        if per_mode not in PER_MODE:
            raise ArgumentError(f"per_mode must be one of {list(PER_MODE)}, got {per_mode!r}")
        if per_mode == "mpc" and horizon is None:
            raise ArgumentError("the switched model's MPC needs a horizon (steps of its plan)")
        self.model = model
        self._d = model.dynamic
        Q = as_array(Q, "Q", shape=(model.nx, model.nx))
        Qd = Q[np.ix_(self._d, self._d)]
        built = []
        for name, m in zip(model.rule.names, model.models, strict=True):
            try:
                built.append(LQRController(m, Qd, R, u_min, u_max) if horizon is None
                             or per_mode == "lqr" else
                             MPC(m, Qd, R, horizon, u_min, u_max, **options))
            except ArgumentError as exc:
                raise ArgumentError(f"the switched model's mode {name!r}: {exc}") from exc
        self.controllers: tuple[Any, ...] = tuple(built)
        self.offsets = np.zeros((2, model.nx)) if offsets is None else \
            as_array(offsets, "offsets", shape=(2, model.nx))
        self.inputs = self._fixed(inputs, u_min, u_max)
        self.per_mode = per_mode
        self.status: Any = None
        self.mode: int | None = None

    def _fixed(self, inputs: Any, u_min: ArrayLike, u_max: ArrayLike
               ) -> tuple[np.ndarray | None, ...]:
        """The modes' fixed inputs, checked: None or a finite (nu,) inside the box."""
        if inputs is None:
            return (None, None)
        if isinstance(inputs, (str, bytes)) or len(inputs) != 2:
            raise ArgumentError(f"inputs must be two entries (one per mode), got {inputs!r:.60}")
        low = np.broadcast_to(np.asarray(u_min, dtype=float), (self.model.nu,))
        high = np.broadcast_to(np.asarray(u_max, dtype=float), (self.model.nu,))
        out = []
        for name, u in zip(self.model.rule.names, inputs, strict=True):
            if u is not None:
                u = as_array(u, f"inputs of mode {name!r}", shape=(self.model.nu,))
                if np.any(u < low) or np.any(u > high):
                    raise ArgumentError(f"the fixed input of mode {name!r} must be inside the "
                                        f"input box, got {u.tolist()}")
                u.flags.writeable = False
            out.append(u)
        return tuple(out)

    def _check(self, X: np.ndarray, name: str, ndim: int) -> np.ndarray:
        X = as_array(X, name)
        if X.ndim != ndim or X.shape[-1] != self.model.nx:
            want = f"({self.model.nx},)" if ndim == 1 else f"(k, {self.model.nx})"
            raise DimensionError(f"{name} must have shape {want}, got {X.shape}")
        return X

    def control(self, x: ArrayLike, x_ref: ArrayLike) -> np.ndarray:
        """The input u (nu,) of the controller of ``x``'s mode, for the state ``x`` (nx,)
        and the reference ``x_ref`` (nx,)."""
        x = self._check(np.asarray(x, dtype=float), "x", 1)
        ref = self._check(np.asarray(x_ref, dtype=float), "x_ref", 1)
        self.mode = m = int(self.model.rule.modes(x[None])[0])
        fixed = self.inputs[m]
        if fixed is not None:
            self.status = Status.SOLVED
            return fixed.copy()
        ctl = self.controllers[m]
        u: np.ndarray = ctl.control(x[self._d], (ref + self.offsets[m])[self._d])
        self.status = ctl.status
        return u

    #: ``control_batch`` takes ``rows`` (the systems the rows are; handed to each mode's).
    batch_rows = True

    def control_batch(self, X: ArrayLike, x_ref: ArrayLike, rows: Any = None) -> np.ndarray:
        """:meth:`control` for k states ``X`` (k, nx) of the systems ``rows`` (k,; default
        0..k-1): U (k, nu), each row by its mode's controller (one batch per mode, told
        which systems its rows are, so that a system keeps its own memory in each mode's
        controller whichever systems share its mode)."""
        X = self._check(np.asarray(X, dtype=float), "X", 2)
        ref = self._check(np.asarray(x_ref, dtype=float), "x_ref", 1)
        systems = np.asarray(batch_systems(rows, len(X)), dtype=int)
        modes = self.model.rule.modes(X)
        U = np.empty((len(X), self.model.nu))
        for m, ctl in enumerate(self.controllers):
            rows = np.flatnonzero(modes == m)
            if not len(rows):
                continue
            fixed = self.inputs[m]
            if fixed is not None:
                U[rows] = fixed
                self.status = Status.SOLVED
                continue
            U[rows] = batch_control(ctl, X[np.ix_(rows, self._d)],
                                    (ref + self.offsets[m])[self._d], systems[rows])
            self.status = ctl.status
        return U

    def reset(self) -> None:
        """Reset every mode's controller (an MPC's warm start) and forget the last step."""
        for ctl in self.controllers:
            ctl.reset()
        self.status = self.mode = None

    def spawn(self) -> SwitchedController:
        """An independent copy: each mode's controller spawned."""
        other = copy.copy(self)
        other.controllers = tuple(c.spawn() for c in self.controllers)
        other.status = other.mode = None
        return other


def mode_options(task: Any) -> dict[str, Any]:
    """The :class:`SwitchedController` keywords of ``task``'s modes
    (``task.extra["modes"]``): ``offsets`` and ``inputs`` where it gives them (a task file's
    ``[modes]``, :mod:`scenarios.gym.task`), else none."""
    spec = getattr(task, "extra", {}).get("modes")
    if not isinstance(spec, dict):
        return {}
    return {key: (tuple(spec[key]) if key == "inputs" else spec[key])
            for key in ("offsets", "inputs") if spec.get(key) is not None}
