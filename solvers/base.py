"""The interface every QP back end implements, the shared status and the result record.

The problem, in the one form every back end accepts::

    minimise    0.5 z' P z + q' z
    subject to  l <= A z <= u          (rows with l == u are equalities)
                lb <= z <= ub          (simple bounds, optional)

``setup`` takes the matrices once; per step ``update`` changes only vectors (``q``, ``l``,
``u``, ``lb``, ``ub``), keeping the sparsity and the finite/infinite pattern of the bounds
fixed; ``warm_start`` gives a primal (and dual) guess; ``solve`` returns a :class:`QPResult`.
A back end never raises on a solver-side failure: that is a status. It raises
:class:`SolverError` only when used wrongly.
"""

import copy
import enum
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from .errors import SolverError

__all__ = ["Status", "QPResult", "QPBackend", "INF"]

# Bounds beyond this are treated as absent (OSQP's convention, shared by all back ends).
INF = 1e30


class Status(enum.StrEnum):
    """Outcome of a solve, shared by all back ends (each maps its codes via ``STATUS_MAP``)."""

    SOLVED = "solved"
    SOLVED_INACCURATE = "solved_inaccurate"
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    MAX_ITER = "max_iter"
    TIME_LIMIT = "time_limit"
    ERROR = "error"

    @property
    def ok(self):
        """True when the solution can be used."""
        return self in (Status.SOLVED, Status.SOLVED_INACCURATE)


@dataclass(slots=True)
class QPResult:
    """Result of :meth:`QPBackend.solve`.

    Attributes
    ----------
    x : ndarray, (n,)
        Primal solution (NaN-filled when the solver gave none).
    status : Status
    iterations : int
    solve_time : float
        Wall time of the solve call, seconds.
    raw_status : object
        The back end's own status code, for diagnosis.
    """

    x: np.ndarray
    status: Status
    iterations: int
    solve_time: float
    raw_status: object = None


def map_status(table, raw):
    """Look ``raw`` up in a back end's ``STATUS_MAP``; unknown codes become ``ERROR``."""
    return table.get(raw, Status.ERROR)


class QPBackend(ABC):
    """Base of the back ends: argument checks and the shared bookkeeping.

    Parameters
    ----------
    tol : float, optional
        Absolute and relative tolerance handed to the solver (its own default if None).
    max_iter : int, optional
        Iteration limit.
    time_limit : float, optional
        Seconds per solve, where the solver supports it.
    **native
        Further settings under the solver's own names, passed through unchanged.

    Attributes
    ----------
    name : str
        Registry name.
    STATUS_MAP : dict
        Native status code -> :class:`Status`.
    n, m : int
        Number of variables and of rows of ``A`` after :meth:`setup`.
    takes_primal_warm_start : bool
    """

    name = "abstract"
    STATUS_MAP = {}
    # True when the solver gains from an explicit primal guess (the MPC then passes the
    # shifted previous plan); False when it carries its own warm start between solves.
    takes_primal_warm_start = False

    def __init__(self, *, tol=None, max_iter=None, time_limit=None, **native):
        self.tol, self.max_iter, self.time_limit = tol, max_iter, time_limit
        self.native = native
        self.n = self.m = None

    # ---- the interface ---------------------------------------------------------------
    def setup(self, P, q, A=None, l=None, u=None, lb=None, ub=None):
        """Take the problem once. ``P`` (n, n) dense or sparse, ``A`` (m, n) or None."""
        q = np.asarray(q, dtype=float)
        n = q.shape[0]
        if P.shape != (n, n):
            raise SolverError(f"P must have shape ({n}, {n}), got {P.shape}")
        if A is not None and A.shape[1:] != (n,):
            raise SolverError(f"A must have shape (m, {n}), got {A.shape}")
        m = 0 if A is None else A.shape[0]
        l, u = _bounds(l, m, -INF, "l"), _bounds(u, m, INF, "u")
        lb, ub = _bounds(lb, n, -INF, "lb"), _bounds(ub, n, INF, "ub")
        self.n, self.m = n, m
        self._problem = (P, q.copy(), A, l, u, lb, ub)  # (callers may reuse their q buffer)
        self._setup(P, q, A, l, u, lb, ub)

    def reset(self):
        """Forget every warm start: the solver is rebuilt as :meth:`setup` left it, with the
        vectors given there (``update`` those that changed before the next solve). After a
        reset the same sequence of problems gives the same answers, bit for bit, as on a
        fresh back end."""
        if self.n is None:
            raise SolverError(f"{self.name}: reset() before setup()")
        self._setup(*self._problem)

    def spawn(self):
        """Another back end of this problem with these settings, as :meth:`reset` leaves this
        one: for an independent second user of the same problem (the matrices are shared,
        read-only; the solver's own state is new)."""
        if self.n is None:
            raise SolverError(f"{self.name}: spawn() before setup()")
        other = copy.copy(self)
        other._setup(*self._problem)
        return other

    def update(self, q=None, l=None, u=None, lb=None, ub=None):
        """Change the vectors of the problem; the matrices stay as set up."""
        if self.n is None:
            raise SolverError(f"{self.name}: update() before setup()")
        self._update(q, l, u, lb, ub)

    def warm_start(self, x=None, y=None):  # noqa: B027 - a no-op unless a back end uses it
        """Start the next solve from primal ``x`` (n,) and, if given, dual ``y`` (m,)."""

    def solve(self):
        """Solve the current problem and return a :class:`QPResult`."""
        if self.n is None:
            raise SolverError(f"{self.name}: solve() before setup()")
        t0 = time.perf_counter()
        x, raw, iterations = self._solve()
        elapsed = time.perf_counter() - t0
        status = map_status(self.STATUS_MAP, raw)
        if x is None or (status.ok and not np.all(np.isfinite(x))):
            x, status = np.full(self.n, np.nan), Status.ERROR if status.ok else status
        return QPResult(x, status, int(iterations), elapsed, raw)

    # ---- for subclasses ----------------------------------------------------------------
    @abstractmethod
    def _setup(self, P, q, A, l, u, lb, ub):
        """Build the solver's workspace; bounds arrive as float arrays with +-INF."""

    @abstractmethod
    def _update(self, q, l, u, lb, ub):
        """Change the vectors that are not None."""

    @abstractmethod
    def _solve(self):
        """Return (x or None, native status, iterations)."""


def _bounds(v, n, default, name):
    if v is None:
        return np.full(n, default)
    v = np.clip(np.asarray(v, dtype=float), -INF, INF)
    if v.shape != (n,):
        raise SolverError(f"{name} must have shape ({n},), got {v.shape}")
    return v


def with_inf(v):
    """A float copy of ``v`` with the +-1e30 "no bound" sentinel turned into +-inf, for the
    solvers (ProxQP, PIQP) that read infinities as absent bounds and would otherwise let the
    huge finite values into their preconditioning."""
    v = np.array(v, dtype=float)
    v[np.abs(v) >= 1e30] *= np.inf
    return v


def dense(M):
    """``M`` as a C-contiguous float ndarray (sparse matrices are densified)."""
    if hasattr(M, "toarray"):
        M = M.toarray()
    return np.ascontiguousarray(M, dtype=float)
