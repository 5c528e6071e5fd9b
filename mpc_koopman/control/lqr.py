"""Infinite-horizon discrete LQR through the Riccati equation, and a clipped LQR controller.

The law is u = u_ss - K (x - x_ref), with u_ss the steady-state input of the affine model at
the reference (see :meth:`LinearModel.steady_input`); the paper's controller without the
affine term is the special case c = 0.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

try:  # np.einsum without its Python wrapper (a large part of a one-system step: docs/rollout.md)
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # numpy < 2
    _einsum = np.einsum

from mpc_koopman.core.errors import (
    ArgumentError,
    DimensionError,
    NotStabilizableError,
    RiccatiError,
)
from mpc_koopman.core.validation import all_finite, as_array, check_box, check_symmetric_psd
from mpc_koopman.models.linear import LinearModel
from solvers import Status

__all__ = ["lqr", "check_stabilizable", "AffineLaw", "law_status", "LQRController"]


def check_stabilizable(A: np.ndarray, B: np.ndarray, *, tol: float = 1e-9) -> None:
    """Raise :class:`NotStabilizableError` unless every mode with |lambda| >= 1 is reachable.

    PBH test: (A, B) is stabilisable iff rank [A - lambda I, B] = n for every eigenvalue
    lambda of A on or outside the unit circle.
    """
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if abs(lam) >= 1.0 - tol:
            M = np.hstack([A - lam * np.eye(n), B])
            s = np.linalg.svd(M, compute_uv=False)
            if s[-1] <= tol * max(1.0, s[0]):
                raise NotStabilizableError(
                    f"(A, B) is not stabilisable: the mode with eigenvalue {lam:.6g} "
                    "cannot be reached by the input"
                )


def lqr(A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike
        ) -> tuple[np.ndarray, np.ndarray]:
    """Discrete-time LQR gain and Riccati solution.

    Minimises sum x' Q x + u' R u subject to x(t+1) = A x + B u with u = -K x.

    Parameters
    ----------
    A : array_like, (nx, nx)
    B : array_like, (nx, nu)
    Q : array_like, (nx, nx)
        State weight, symmetric positive semi-definite.
    R : array_like, (nu, nu)
        Input weight, symmetric positive definite.

    Returns
    -------
    K : ndarray, (nu, nx)
        Gain of u = -K x.
    P : ndarray, (nx, nx)
        Solution of the discrete algebraic Riccati equation.

    Raises
    ------
    DimensionError
        A shape disagrees.
    ArgumentError
        Q is not symmetric PSD or R is not symmetric PD, or an entry is not finite.
    NotStabilizableError
        (A, B) has an unstable mode the input cannot reach.
    RiccatiError
        The Riccati solver failed (for instance an unobservable mode on the unit circle).

    Examples
    --------
    >>> K, P = lqr([[1.0]], [[1.0]], [[1.0]], [[1.0]])
    >>> round(float(K[0, 0]), 6)
    0.618034
    """
    A = as_array(A, "A", ndim=2)
    nx = A.shape[0]
    A = as_array(A, "A", shape=(nx, nx))
    B = as_array(B, "B", ndim=2)
    nu = B.shape[1]
    B = as_array(B, "B", shape=(nx, nu))
    Q = check_symmetric_psd(as_array(Q, "Q", shape=(nx, nx)), "Q")
    R = check_symmetric_psd(as_array(R, "R", shape=(nu, nu)), "R", definite=True)
    check_stabilizable(A, B)
    try:
        P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        msg = f"the discrete Riccati equation has no stabilising solution: {exc}"
        raise RiccatiError(msg) from exc
    if not np.all(np.isfinite(P)):
        raise RiccatiError("the discrete Riccati solution is not finite")
    P = 0.5 * (P + P.T)
    BtP = B.T @ P
    K = np.linalg.solve(R + BtP @ B, BtP @ A)
    return K, P


@dataclass(frozen=True, eq=False)
class AffineLaw:
    """The clipped affine law u = clip(u0 - K x, u_min, u_max): one law, or one per row.

    ``u0``, ``u_min``, ``u_max`` (1, nu) or (k, nu); ``K`` (nu, nx) or (k, nu, nx). Each row's
    product is summed in the same order whatever the other rows (``einsum``). A finite state
    whose product overflows is evaluated scaled to unit size and back, s (u0 / s - K (x / s))
    with s = max |x_i|: the law's value or its signed infinity, never NaN.
    """

    u0: np.ndarray
    K: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """The inputs (k, nu) for the states ``X`` (k, nx)."""
        return self.apply(X)[0]

    def apply(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """``(U, raw, finite)`` for the states ``X`` (k, nx): the inputs, the values before
        the clip, (k, nu) each (not finite in the rows of non-finite states, inf where a
        value overflows), and whether those were all finite at once (False: a non-finite
        state, or a row evaluated scaled)."""
        raw = self.u0 - _einsum("...ij,...j->...i", self.K, X)
        finite = all_finite(raw) or bool(np.isfinite(raw).all())
        if not finite:
            raw = self._rescaled(X, raw)
        return np.minimum(np.maximum(raw, self.u_min), self.u_max), raw, finite

    def _rescaled(self, X: np.ndarray, raw: np.ndarray) -> np.ndarray:
        """``raw``, the rows of finite states whose value is not finite evaluated scaled."""
        rows = np.isfinite(X).all(axis=1) & ~np.isfinite(raw).all(axis=1)
        if not rows.any():
            return raw
        Xs = X[rows]
        s = np.abs(Xs).max(axis=1, keepdims=True)
        u0 = np.broadcast_to(self.u0, raw.shape)[rows]
        K = np.broadcast_to(self.K, raw.shape + X.shape[1:])[rows]
        raw = raw.copy()
        raw[rows] = s * (u0 / s - np.einsum("kij,kj->ki", K, Xs / s))
        return raw


def law_status(U: np.ndarray, raw: np.ndarray) -> Status:
    """``Status.CLIPPED`` when the inputs ``U`` of an :class:`AffineLaw` differ from its
    values before the clip ``raw`` (as :meth:`AffineLaw.apply` returns them), else
    ``Status.SOLVED``."""
    return Status.CLIPPED if U.tolist() != raw.tolist() else Status.SOLVED


class LQRController:
    """Clipped LQR on an affine model: u = clip(u_ss(x_ref) - K (x - x_ref), u_min, u_max).

    Parameters
    ----------
    model : LinearModel
    Q : array_like, (nx, nx)
    R : array_like, (nu, nu)
    u_min, u_max : array_like, (nu,) or float
        Input bounds; ``-inf`` (``u_min``) / ``inf`` (``u_max``) for none, never NaN.

    Attributes
    ----------
    K : ndarray, (nu, nx)
    P : ndarray, (nx, nx)
    status : Status or None
        ``Status.SOLVED`` when the last inputs lay inside the bounds, ``Status.CLIPPED`` when
        one was clipped, None before the first.

    Raises
    ------
    TypeError
        ``model`` is not a LinearModel.
    DimensionError, ArgumentError
        As :func:`lqr`, and bounds refused by :func:`~mpc_koopman.core.validation.check_box`.
    """

    def __init__(self, model: LinearModel, Q: ArrayLike, R: ArrayLike,
                 u_min: ArrayLike = -np.inf, u_max: ArrayLike = np.inf) -> None:
        if not isinstance(model, LinearModel):
            raise TypeError(f"model must be a LinearModel, got {type(model).__name__}")
        self.model = model
        self.Q = as_array(Q, "Q", shape=(model.nx, model.nx))
        self.R = as_array(R, "R", shape=(model.nu, model.nu))
        self.u_min, self.u_max = check_box(u_min, u_max, "u", model.nu)
        self.K, self.P = lqr(model.A, model.B, self.Q, self.R)
        self._ref: np.ndarray | None = None  # the reference of the cached law, read-only
        self._law: AffineLaw | None = None
        self.status: Status | None = None

    def steady_input(self, x_ref: ArrayLike) -> np.ndarray:
        """u_ss for ``x_ref`` (nx,): the input that holds the affine model at the reference."""
        return self.model.steady_input(x_ref)

    def affine_law(self, x_ref: ArrayLike) -> AffineLaw:
        """The law at ``x_ref`` (nx,): an :class:`AffineLaw`, u0 = u_ss(x_ref) + K x_ref.

        Worked out once per reference (a read-only ``x_ref``, as
        :class:`~mpc_koopman.SharedController` passes, is not even compared again). Raises
        DimensionError or ArgumentError for an ``x_ref`` that is not a finite vector (nx,) or
        so large that u0 overflows.
        """
        law = self._law
        if law is not None and x_ref is self._ref:  # (before the first law: None is no x_ref)
            return law
        x_ref = as_array(x_ref, "x_ref", shape=(self.model.nx,))
        if law is None or self._ref is None or not np.array_equal(x_ref, self._ref):
            u0 = self.steady_input(x_ref) + self.K @ x_ref
            if not np.isfinite(u0).all():
                raise ArgumentError(f"x_ref is too large: the law's offset u_ss + K x_ref "
                                    f"overflows, got x_ref = {x_ref}")
            # (rows (1, nu): the arithmetic of one system, the common case, without broadcasting)
            law = self._law = AffineLaw(u0[None], self.K, self.u_min[None], self.u_max[None])
        if x_ref.flags.writeable:
            x_ref = x_ref.copy()
            x_ref.flags.writeable = False
        self._ref = x_ref
        return law

    def control(self, x: ArrayLike, x_ref: ArrayLike) -> np.ndarray:
        """The clipped LQR input u (nu,), finite and in the box, for the state ``x`` (nx,) and
        the reference ``x_ref`` (nx,).

        Raises DimensionError for a shape, ArgumentError for a non-finite or non-numeric
        ``x`` or ``x_ref``, OverflowError where the input is infinite on an open side of the
        box.
        """
        return self._evaluate(x, x_ref, "x", 1)[0]

    #: ``control_batch`` takes ``rows`` (a law without memory: which systems does not matter).
    batch_rows = True

    def control_batch(self, X: ArrayLike, x_ref: ArrayLike, rows: Any = None) -> np.ndarray:
        """:meth:`control` for k states ``X`` (k, nx), one product: U (k, nu); ``status`` is
        ``Status.CLIPPED`` when any row was clipped. ``rows``: the systems the rows are
        (without memory, the answer is the same). Raises as :meth:`control`."""
        return self._evaluate(X, x_ref, "X", 2)

    def _evaluate(self, X: ArrayLike, x_ref: ArrayLike, name: str, ndim: int) -> np.ndarray:
        """The law for the states ``X`` (as ``ndim``-dimensional rows of nx); sets ``status``."""
        nx = self.model.nx
        if type(X) is not np.ndarray or X.dtype != float:
            X = as_array(X, name, finite=False)
        if X.ndim != ndim or X.shape[-1] != nx:
            want = f"({nx},)" if ndim == 1 else f"(k, {nx})"
            raise DimensionError(f"{name} must have shape {want}, got {X.shape}")
        U, raw, finite = self.affine_law(x_ref).apply(X.reshape(-1, nx))
        if not finite:  # (a non-finite entry of a state makes every value of its row so)
            if not np.isfinite(X).all():
                raise ArgumentError(f"{name} must be finite, got {X}")
            if not np.isfinite(U).all():
                raise OverflowError(f"the LQR input {U} is infinite and the box {self.u_min}"
                                    f" .. {self.u_max} leaves that side open")
        self.status = law_status(U, raw)
        return U

    def reset(self) -> None:
        """Forget the last input (LQR has no other per-episode state)."""
        self.status = None

    def spawn(self) -> LQRController:
        """A controller of the same law (the gain and the cached law shared: both are only
        read) with its own status, as :meth:`reset` leaves one."""
        other = copy.copy(self)
        other.reset()
        return other
