"""The problem every MPC formulation is built from, the size of its QP, and the protocol
:class:`~mpc_koopman.control.mpc.MPC` calls (docs/mpc.md: the forms, when each method is called, how
a lifted and a time-varying form would fit)."""

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_scalar

__all__ = ["MPCProblem", "Formulation", "MAX_QP_BYTES", "check_size", "qp_sizes", "qp_bytes"]


@dataclass(frozen=True, eq=False)
class MPCProblem:
    """One MPC problem on x(t+1) = A x + B u + c, as :class:`~mpc_koopman.control.mpc.MPC` checked it:
    A (nx, nx), B (nx, nu), c (nx,); weights Q (nx, nx), R (nu, nu), terminal P (nx, nx);
    horizon N; boxes u_min, u_max (nu,) and x_min, x_max (nx,) on x_1..x_N (+-inf where
    open); rate limit du_max (nu,) or None; soft state bounds (slacks of linear weight
    slack_weight plus a unit quadratic term) or hard."""

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    N: int
    u_min: np.ndarray
    u_max: np.ndarray
    x_min: np.ndarray
    x_max: np.ndarray
    du_max: np.ndarray | None = None
    soft: bool = True
    slack_weight: float = 1e3

    @property
    def bounded(self):
        """Indices (nb,) of the states with a finite bound."""
        return np.flatnonzero(np.isfinite(self.x_min) | np.isfinite(self.x_max))


class Formulation(ABC):
    """An :class:`MPCProblem` (``problem``) in a form its back end (``backend``) solves;
    ``name`` is what ``MPC(..., form=name)`` takes."""

    name = "abstract"

    @abstractmethod
    def set_reference(self, x_ref, u_ss):
        """Fix what depends on x_ref (nx,) and its steady input u_ss (nu,), forget the
        solution; the first call sets the back end up."""

    @abstractmethod
    def update(self, x, u_prev=None, rate0=None):
        """The vectors at state x (nx,); a rate limit holds |u_0 - u_prev| <= rate0 (nu,)."""

    @abstractmethod
    def solve(self):
        """(solvers.Status, iterations) of the problem of the last :meth:`update` (0
        iterations: no solver called; -1: the solver does not tell)."""

    @abstractmethod
    def first_input(self):
        """u_0 (nu,) of the last solution (after a solve whose status is ok)."""

    @abstractmethod
    def plan(self):
        """Inputs (N, nu), states (N+1, nx) from x_0 = x, slacks (N, nb) of the solution."""

    def shift(self):
        """The solution one step ahead (n,), a warm start's primal guess, or None."""
        return None

    @abstractmethod
    def forget(self):
        """No warm start from the last solution."""

    @abstractmethod
    def reset(self):
        """As constructed (after the reference of construction is set again)."""

    @abstractmethod
    def spawn(self):
        """The problem with its own vectors and back end (set its reference, reset it)."""


#: Largest memory, in bytes, the QP of one MPC may need (1 GiB; see :func:`check_size`).
MAX_QP_BYTES = 2**30


def qp_sizes(nx, nu, N, n_bounded=0, rate_limit=False, soft=True, sparse=None,
             soft_rows=False):
    """(n, m): variables and constraint rows of the QP of the condensed or sparse form.

    Condensed: n = N nu (+ N n_bounded slacks when soft, unless the back end takes
    ``soft_rows``), m = N n_bounded state rows (2 N n_bounded with slacks) + N nu rate rows
    (or none). Sparse (``sparse``, by default when ``n_bounded`` > 0): n = N (nx + nu) (+ N
    n_bounded slacks when soft), m = N nx dynamics rows + 2 N n_bounded (soft; hard: N
    n_bounded) state rows + the rate rows."""
    rate = N * nu if rate_limit else 0
    slacks = N * n_bounded if soft else 0
    if not (bool(n_bounded) if sparse is None else sparse):
        slacks = 0 if soft_rows else slacks
        return N * nu + slacks, (2 if slacks else 1) * N * n_bounded + rate
    return N * (nx + nu) + slacks, N * nx + (2 if soft else 1) * N * n_bounded + rate


def qp_bytes(nx, nu, N, n_bounded=0, rate_limit=False, soft=True, dense=True, sparse=None,
             soft_rows=False):
    """Upper estimate of the memory, in bytes, that building and solving the QP takes.

    8 bytes times the sum of what every form builds: 3 N^2 nx nu (Su, Su' Q and a product
    of that size), 3 (N nu)^2 (the condensed Hessian, its Cholesky factor, a temporary),
    8 N nx^2 (the powers of A, Sx, Sd, the stacked weights; the sparse form's block
    diagonals), 4 N nx nu (F, G and the unconstrained law), the condensed form's dense rows
    m n; and of what the back end holds: 3 (2n + m)^2 for one that holds the QP ``dense``
    (DAQP, ProxQP: the matrices, the bounds as rows, the KKT system and its factorisation),
    for a sparse one 3 (n + m)^2 in the condensed form (whose Hessian is dense) and nothing
    more in the sparse form; (n, m) as :func:`qp_sizes`, the sparse form by default when
    ``n_bounded`` > 0 and the back end is not ``dense`` (as ``MPC(..., form="auto")`` for
    all but ProxQP, which prefers the sparse form).
    Vectors, O(N (nx + nu)), are left out.
    """
    sparse = (bool(n_bounded) and not dense) if sparse is None else sparse
    n, m = qp_sizes(nx, nu, N, n_bounded, rate_limit, soft, sparse, soft_rows)
    solver = 3 * (2 * n + m) ** 2 if dense else 0 if sparse else 3 * (n + m) ** 2
    built = 3 * N * N * nx * nu + 3 * (N * nu) ** 2 + 8 * N * nx * nx + 4 * N * nx * nu
    return 8 * (built + (0 if sparse else m * n) + solver)


def check_size(nx, nu, horizon, *, n_bounded=0, rate_limit=False, soft=True, dense=True,
               sparse=None, soft_rows=False):
    """Refuse an MPC problem whose QP would need more than :data:`MAX_QP_BYTES`: the MPC's
    check before it builds anything, for a program that builds one late to call first.

    Parameters
    ----------
    nx, nu, horizon : int
        States, inputs, horizon N, each >= 1.
    n_bounded : int
        States with a finite bound, in [0, nx].
    rate_limit, soft : bool
        ``du_max`` given; soft state bounds (slacks).
    dense : bool
        The back end holds the QP dense (``solvers.get(name).holds_dense``; the default, the
        larger estimate).
    sparse : bool, optional
        The sparse form; by default when ``n_bounded`` > 0 and not ``dense`` (as
        ``MPC(..., form="auto")``).
    soft_rows : bool
        The back end takes soft rows (``solvers.get(name).takes_soft_rows``): the condensed
        form's soft bounds need no slack variables.

    Returns
    -------
    int
        The estimate, bytes (:func:`qp_bytes`).

    Raises
    ------
    ArgumentError
        A size out of its domain, or an estimate above the limit (the message gives both and
        the largest horizon that fits).

    Examples
    --------
    >>> check_size(6, 2, 30)
    771840
    >>> check_size(6, 2, 100_000)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    mpc_koopman.core.errors.ArgumentError: horizon 100000 with nx = 6, nu = 2 needs about ...
    """
    for value, name in ((nx, "nx"), (nu, "nu"), (horizon, "horizon")):
        check_scalar(value, name, low=1, integer=True)
    check_scalar(n_bounded, "n_bounded", low=0, high=nx, integer=True)
    form = (n_bounded, bool(rate_limit), bool(soft), bool(dense), sparse, bool(soft_rows))
    need = qp_bytes(nx, nu, horizon, *form)
    if need <= MAX_QP_BYTES:
        return need
    lo, hi = 0, horizon  # the largest horizon that fits, by bisection (the estimate grows)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if qp_bytes(nx, nu, mid, *form) <= MAX_QP_BYTES else (lo, mid)
    fits = f"the largest horizon that fits is {lo}" if lo else "no horizon fits"
    raise ArgumentError(
        f"horizon {horizon} with nx = {nx}, nu = {nu} needs about {need / 2**30:.3g} GiB for "
        f"the QP, above the limit of {MAX_QP_BYTES / 2**30:.3g} GiB "
        f"(mpc_koopman.control.mpc.MAX_QP_BYTES); {fits}"
    )
