"""The Controller protocol: what a gate, a study, the rollout engine or a front end may ask of
a controller.

Every controller of the toolkit (:class:`~mpc_koopman.control.lqr.LQRController`,
:class:`~mpc_koopman.control.mpc.MPC`, :class:`~mpc_koopman.control.mpc.lifted.LiftedMPC`,
:class:`~mpc_koopman.control.mpc.ltv.RelinearizedMPC`) is a :class:`Controller`:

* ``control(x, x_ref) -> u`` (nu,): the input for the state ``x`` (nx,) towards ``x_ref``
  (nx,), finite and inside the controller's input box;
* ``reset()``: a new episode (no plan, warm start or status kept);
* ``spawn()``: an independent copy of the same problem, as :meth:`reset` leaves one, so that
  several trials fly at once without sharing memory;
* ``status``: the last call's :class:`solvers.Status` (None before the first);
* ``model``: the model it controls (its ``nx`` and ``nu`` size the shared step).

Four capabilities are optional, each its own protocol so that a check is one ``isinstance``:

* :class:`BatchController`: ``control_batch(X, x_ref) -> U`` (k, nu), row i as ``control``
  of ``X[i]`` would answer for a system of its own; one whose class sets ``batch_rows``
  also takes ``rows=`` (k,), the systems the rows are, so that a batch of some systems (a
  mode's, the finite ones) keeps each system's memory (:func:`batch_control`);
* :class:`AffineController`: ``affine_law(x_ref)``, an
  :class:`~mpc_koopman.control.lqr.AffineLaw` (u = clip(u0 - K x)) where the law is affine in
  the state; the rollout engine stacks the laws of many trials into one product;
* :class:`Informed` and :class:`BatchInformed`: ``applied(u)`` / ``applied_batch(U)``, told
  the input the system received after each ``control`` / ``control_batch`` call (a gate's,
  not u*), for a controller whose next answer depends on it (a model with delays keeps the
  past inputs in its state).

The protocol's parts are protocols too (:class:`HasModel`, :class:`HasStatus`,
:class:`Resettable`, :class:`Spawnable`, :class:`Boxed`): a user's object needs only
``control`` (:class:`Controls`) to be used by :class:`~mpc_koopman.SharedController`, which
then uses each further part the object offers and does without the others (no status, no
reset, no copies: the rollout engine flies its trials one at a time).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from solvers import Status

__all__ = [
    "Controls",
    "HasModel",
    "HasStatus",
    "Resettable",
    "Spawnable",
    "Boxed",
    "Controller",
    "BatchController",
    "AffineController",
    "Informed",
    "BatchInformed",
    "batch_control",
    "batch_applied",
]


@runtime_checkable
class Controls(Protocol):
    """The one method every controller has: ``control(x, x_ref) -> u`` (nu,)."""

    def control(self, x: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """The input u (nu,) for the state ``x`` (nx,) towards the reference ``x_ref`` (nx,)."""
        ...


@runtime_checkable
class HasModel(Protocol):
    """A controller that names its model (``nx``, ``nu``)."""

    model: Any


@runtime_checkable
class HasStatus(Protocol):
    """A controller that reports how its last input was found."""

    status: Status | None


@runtime_checkable
class Resettable(Protocol):
    """A controller with per-episode memory to forget."""

    def reset(self) -> None:
        """Forget the last episode."""
        ...


@runtime_checkable
class Spawnable(Protocol):
    """A controller that makes independent copies of itself."""

    def spawn(self) -> Any:
        """A copy of the same problem with its own memory, as :meth:`reset` leaves one."""
        ...


@runtime_checkable
class Boxed(Protocol):
    """A controller whose inputs lie in the box ``[u_min, u_max]`` (nu,) each."""

    u_min: np.ndarray
    u_max: np.ndarray


@runtime_checkable
class Controller(Controls, HasModel, HasStatus, Resettable, Spawnable, Protocol):
    """The full protocol (module docstring): ``control``, ``reset``, ``spawn``, ``status``,
    ``model``. Every controller :func:`~mpc_koopman.control.factory.make_controller` builds is
    one."""


@runtime_checkable
class BatchController(Protocol):
    """The optional batch: ``control_batch(X, x_ref) -> U`` (k, nu)."""

    def control_batch(self, X: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """The inputs (k, nu) for the states ``X`` (k, nx), row i a system of its own."""
        ...


@runtime_checkable
class AffineController(Protocol):
    """The optional affine law: ``affine_law(x_ref)`` -> an
    :class:`~mpc_koopman.control.lqr.AffineLaw` (``K`` (nu, nx), ``u0`` (1, nu) and the box),
    u = clip(u0 - K x, u_min, u_max) for every state."""

    def affine_law(self, x_ref: np.ndarray) -> Any:
        """The law at the reference ``x_ref`` (nx,)."""
        ...


@runtime_checkable
class Informed(Protocol):
    """The optional feedback: ``applied(u)`` after ``control``, with the input ``u`` (nu,)
    the system received (after the gate; u* only under autonomy)."""

    def applied(self, u: np.ndarray) -> None:
        """Take ``u`` (nu,) as the input applied at the state of the last ``control`` call."""
        ...


@runtime_checkable
class BatchInformed(Protocol):
    """The optional batch feedback: ``applied_batch(U)`` after ``control_batch``, row i the
    input applied to the system of row i of that call."""

    def applied_batch(self, U: np.ndarray) -> None:
        """Take ``U`` (k, nu) as the inputs applied at the states of the last batch."""
        ...


def batch_control(controller: Any, X: np.ndarray, x_ref: np.ndarray,
                  rows: Any = None) -> np.ndarray:
    """u* (k, nu) of ``controller`` for the k >= 1 states ``X`` (k, nx) of the systems
    ``rows`` (k,; default 0..k-1): its ``control_batch`` (told ``rows`` where its class sets
    ``batch_rows``), else its ``control`` on each row."""
    if isinstance(controller, BatchController):
        if rows is not None and getattr(controller, "batch_rows", False):
            return controller.control_batch(X, x_ref, rows=rows)  # type: ignore[call-arg]
        return controller.control_batch(X, x_ref)
    return np.stack([np.asarray(controller.control(x, x_ref), dtype=float) for x in np.array(X)])


def batch_applied(controller: Any, U: np.ndarray, rows: Any = None) -> None:
    """Tell a :class:`BatchInformed` ``controller`` the inputs ``U`` (k, nu) the systems
    ``rows`` (k,) of its last batch received (``rows`` where its class sets ``batch_rows``)."""
    if rows is not None and getattr(controller, "batch_rows", False):
        controller.applied_batch(U, rows=rows)
    else:
        controller.applied_batch(U)
