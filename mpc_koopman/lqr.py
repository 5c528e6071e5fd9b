"""Infinite-horizon discrete LQR through the Riccati equation, and a clipped LQR controller.

The law is u = u_ss - K (x - x_ref), with u_ss the steady-state input of the affine model at
the reference (see :meth:`LinearModel.steady_input`); the paper's controller without the
affine term is the special case c = 0.
"""

from math import isfinite
from operator import mul

import numpy as np
import scipy.linalg

from .errors import ArgumentError, DimensionError, NotStabilizableError, RiccatiError
from .linear_model import LinearModel
from .validation import as_array, check_box, check_symmetric_psd

__all__ = ["lqr", "check_stabilizable", "LQRController"]


def check_stabilizable(A, B, *, tol=1e-9):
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


def lqr(A, B, Q, R):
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
    status : str
        ``"optimal"`` when the law's input lay inside the bounds, ``"clipped"`` otherwise.

    Raises
    ------
    TypeError
        ``model`` is not a LinearModel.
    DimensionError, ArgumentError
        As :func:`lqr`, and bounds refused by :func:`~mpc_koopman.validation.check_box`.

    Notes
    -----
    A state so large that K x overflows still gets the input of the law, saturated: the law
    is evaluated on x scaled to unit size and scaled back. Only where that input is infinite
    and its side of the box open is there no finite answer (``OverflowError``).
    """

    def __init__(self, model, Q, R, u_min=-np.inf, u_max=np.inf):
        if not isinstance(model, LinearModel):
            raise TypeError(f"model must be a LinearModel, got {type(model).__name__}")
        self.model = model
        self.Q = as_array(Q, "Q", shape=(model.nx, model.nx))
        self.R = as_array(R, "R", shape=(model.nu, model.nu))
        self.u_min, self.u_max = check_box(u_min, u_max, "u", model.nu)
        self.K, self.P = lqr(model.A, model.B, self.Q, self.R)
        self._K = self.K.tolist()
        self._lo, self._hi = self.u_min.tolist(), self.u_max.tolist()
        self._ref = None
        self._clipped = None

    def steady_input(self, x_ref):
        """u_ss for ``x_ref`` (nx,): the input that holds the affine model at the reference."""
        return self.model.steady_input(x_ref)

    def law(self, x_ref):
        """The law at ``x_ref`` (nx,) as u = clip(u0 - K x, u_min, u_max): ``(u0, K)``,
        ndarrays (nu,) and (nu, nx), with u0 = u_ss(x_ref) + K x_ref."""
        x_ref = np.asarray(x_ref, dtype=float)
        return self.steady_input(x_ref) + self.K @ x_ref, self.K

    def control(self, x, x_ref):
        """The clipped LQR input for state ``x`` (nx,) and reference ``x_ref`` (nx,).

        Returns
        -------
        u : ndarray, (nu,)
            Finite, inside [u_min, u_max].

        Raises
        ------
        DimensionError
            ``x`` or ``x_ref`` has the wrong shape.
        ArgumentError
            ``x`` or ``x_ref`` is not finite (or not numeric).
        OverflowError
            The law's input is infinite on a side the box leaves open (see the Notes).
        """
        try:
            x = np.asarray(x, dtype=float)
        except OverflowError as exc:  # a Python int beyond the floats
            raise ArgumentError("x must be finite, found a value beyond the float range") from exc
        except (TypeError, ValueError) as exc:
            raise ArgumentError(f"x must be a numeric array, got {type(x).__name__}") from exc
        if x.ndim != 1:
            raise DimensionError(f"x must have shape ({self.model.nx},), got {x.shape}")
        return np.array(self.control_list(x.tolist(), x_ref))

    def control_list(self, x, x_ref):
        """:meth:`control` for ``x`` a list of floats, returning a list: the flying loop's hot
        path (a (nu, nx) product on Python floats beats numpy's per-call overhead)."""
        # u = u_ss - K (x - x_ref) = u0 - K x, with u0 cached for the (usually one) goal. The
        # cache is keyed on a read-only array: when the caller passes that very array (as
        # SharedController does), it cannot have changed and the comparison is skipped.
        if x_ref is not self._ref:
            x_ref = as_array(x_ref, "x_ref", shape=(self.model.nx,))
            if self._ref is None or not np.array_equal(x_ref, self._ref):
                u0 = self.law(x_ref)[0]
                if not np.isfinite(u0).all():
                    raise ArgumentError(f"x_ref is too large: the law's offset u_ss + K x_ref "
                                        f"overflows, got x_ref = {x_ref}")
                self._u0 = u0.tolist()
            if x_ref.flags.writeable:
                x_ref = x_ref.copy()
                x_ref.flags.writeable = False
            self._ref = x_ref
        if len(x) != self.model.nx:
            raise DimensionError(f"x must have {self.model.nx} entries, got {len(x)}")
        u = [c - sum(map(mul, row, x)) for c, row in zip(self._u0, self._K)]
        if not isfinite(sum(u)):  # every entry of x enters every u: a NaN or inf shows here
            u = self._scaled(x)
        out = [min(max(v, lo), hi) for v, lo, hi in zip(u, self._lo, self._hi)]
        self._clipped = u != out
        if not isfinite(sum(out)):
            raise OverflowError(f"the LQR input {out} is infinite and the box {self._lo} .. "
                                f"{self._hi} leaves that side open")
        return out

    def _scaled(self, x):
        """u0 - K x for a finite ``x`` whose product overflows: s (u0 / s - K (x / s)) with
        s = max |x_i|, so each entry is the law's value or its signed infinity, never NaN."""
        if not all(map(isfinite, x)):
            raise ArgumentError(f"x must be finite, got {x}")
        s = max(map(abs, x))
        unit = [v / s for v in x]
        return [s * (c / s - sum(map(mul, row, unit))) for c, row in zip(self._u0, self._K)]

    @property
    def status(self):
        """``"optimal"`` when the last input lay inside the bounds, ``"clipped"`` otherwise."""
        if self._clipped is None:
            return "not-run"
        return "clipped" if self._clipped else "optimal"

    def reset(self):
        """Forget the last input (LQR has no other per-episode state)."""
        self._clipped = None
