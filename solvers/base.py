"""The interface every QP back end implements, the shared status and the result record.

The problem, in the one form every back end accepts::

    minimise    0.5 z' P z + q' z
    subject to  l <= A z <= u          (rows with l == u are equalities)
                lb <= z <= ub          (simple bounds, optional)

with, on a back end that ``takes_soft_rows`` (DAQP), rows that may leave [l, u] at a cost
(``setup(..., soft=...)``: linear plus quadratic in the distance, an exact penalty).
``setup`` takes the matrices once; per step ``update`` changes only vectors (``q``, ``l``,
``u``, ``lb``, ``ub``), keeping the sparsity and the finite/infinite pattern of the bounds
fixed; ``warm_start`` gives a primal (and dual) guess; ``solve`` returns a :class:`QPResult`.
A failure in a solve is a status, never an exception (the errors: :mod:`solvers.errors`).
Bounds updated to cross (l > u or lb > ub) are not handed to the solver: ``solve`` reports
``Status.INFEASIBLE`` until they uncross.
"""

from __future__ import annotations

import copy
import difflib
import enum
import math
import numbers
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from solvers.errors import NonFiniteDataError, SettingError, SolverUsageError

__all__ = ["Status", "QPResult", "QPBackend", "INF", "MAX_ITER_LIMIT", "GENERIC_SETTINGS"]

# Bounds beyond this are treated as absent (OSQP's convention, shared by all back ends).
INF = 1e30
#: Largest ``max_iter`` a back end takes: the solvers hold it in a C ``int``.
MAX_ITER_LIMIT = 2**31 - 1
#: The settings every back end takes under these names and translates to its solver's own
#: (each back end names its solver's: :attr:`QPBackend.generic_names`).
GENERIC_SETTINGS = ("tol", "max_iter", "time_limit")
#: A solver's own names of the generic settings: (the settings ``tol`` sets, the iteration
#: cap, the time limit or None).
GenericNames = tuple[tuple[str, ...], str | None, str | None]


class Status(enum.StrEnum):
    """Outcome of a solve, shared by all back ends (each maps its codes via ``STATUS_MAP``)."""

    SOLVED = "solved"
    CLIPPED = "clipped"  # an unconstrained optimum clipped onto the input box (the LQR)
    SOLVED_INACCURATE = "solved_inaccurate"
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    MAX_ITER = "max_iter"
    TIME_LIMIT = "time_limit"
    NON_FINITE = "non_finite"  # an answer with NaN or inf, discarded
    STATE_LIMIT = "state_limit"  # a state beyond the controller's magnitude limit
    ERROR = "error"

    @property
    def ok(self) -> bool:
        """True when the solution can be used."""
        # (by identity with module constants: a member looked up on the class and an enum's
        # hash run in Python cost more, and the MPC's step makes three such tests;
        # docs/mpc.md has the cost)
        return self is _SOLVED or self is _SOLVED_INACCURATE


_SOLVED, _SOLVED_INACCURATE = Status.SOLVED, Status.SOLVED_INACCURATE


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


def map_status(table: dict[Any, Status], raw: Any) -> Status:
    """Look ``raw`` up in a back end's ``STATUS_MAP``; unknown codes become ``ERROR``."""
    return table.get(raw, Status.ERROR)


class QPBackend(ABC):
    """Base of the back ends: argument checks and the shared bookkeeping.

    Parameters
    ----------
    tol : float, optional
        Absolute and relative tolerance handed to the solver (its own default if None);
        finite, > 0.
    max_iter : int, optional
        Iteration limit, 1 <= max_iter <= :data:`MAX_ITER_LIMIT`. Every back end has a
        default cap, so a solve always ends.
    time_limit : float, optional
        Seconds per solve, finite, > 0: the solver's own time limit where it has one, else
        an iteration cap sized from it (each back end says how).
    **native
        Further settings under the solver's own names (:meth:`native_settings`), passed
        through unchanged.

    Raises
    ------
    SettingError
        A generic setting of the wrong type or outside its domain, or a native setting the
        solver does not know (the message lists those it knows) or refuses the value of.

    Attributes
    ----------
    name : str
        Registry name.
    STATUS_MAP : dict
        Native status code -> :class:`Status`.
    n, m : int
        Number of variables and of rows of ``A`` after :meth:`setup`.
    takes_primal_warm_start : bool
        The solver gains from an explicit primal guess (the MPC then passes the shifted
        previous plan), not carrying its own warm start between solves.
    holds_dense : bool
        The matrices are held dense (DAQP, ProxQP, dense qpsolvers solvers): memory and time
        grow with (n + m)^2 and (n + m)^3 even for a sparse problem.
    takes_cvxpy_problems : bool
        The back end also solves a cvxpy problem built elsewhere (the cvxpy back ends'
        ``solve_problem``: what the MPC's cvxpy formulation runs on).
    takes_soft_rows : bool
        :meth:`setup` takes ``soft``: rows that may leave their bounds at a cost, which the
        solver handles itself (DAQP), so that a caller need not add slack variables.
    takes_rows : bool
        The back end solves problems with rows of ``A``; False for one that solves the box
        alone (``boxqp``), whose :meth:`setup` refuses rows.
    updates_exactly : bool
        After :meth:`reset`, an :meth:`update` of some vectors and then of others leaves the
        solver as the update of the others alone would, bit for bit (a solver that keeps
        the vectors as given; not OSQP or PIQP, whose answers move in the last digit).
    prefers_dense_form : bool
        The back end is best given a small dense problem rather than a larger sparse one
        (the MPC's condensed form with state bounds): by default when it ``holds_dense``.
    generic_names : tuple
        ``(tols, max_iter, time_limit)``: the solver's own names of the generic settings,
        the settings that ``tol`` sets (a tuple), the iteration cap and the time limit (a
        name, or None when the solver has none). Each back end declares its solver's; a
        back end that passes settings through a wrapper (cvxpy, qpsolvers) sets them per
        wrapped solver (:func:`solvers.wrapped.generic_names`).
    """

    name = "abstract"
    STATUS_MAP: dict[object, Status] = {}
    generic_names: GenericNames = ((), None, None)
    _crossed: bool
    _pending_q: np.ndarray | None
    takes_primal_warm_start = False
    holds_dense = True
    takes_cvxpy_problems = False
    takes_soft_rows = False
    takes_rows = True
    updates_exactly = False

    @property
    def prefers_dense_form(self) -> bool:
        return self.holds_dense

    def __init__(self, *, tol: float | None = None, max_iter: int | None = None,
                 time_limit: float | None = None, **native: Any) -> None:
        self.tol = _positive_real(tol, "tol", self.name)
        self.max_iter = _iteration_cap(max_iter, self.name)
        self.time_limit = _positive_real(time_limit, "time_limit", self.name)
        known = self.native_settings()
        if known is not None:
            for key in native:
                if key not in known:
                    raise SettingError(_unknown(self.name, key, known))
        self._check_values(native)
        self.native = native
        self.n: Any = None  # (int after setup)
        self.m: Any = None
        self._pace = 0.0  # the longest seconds per iteration seen (see _capped_solve)

    @abstractmethod
    def native_settings(self) -> frozenset[str] | None:
        """The names of the solver's own settings this back end passes through (a set), or
        None when the solver cannot list them (it then checks them itself, at setup)."""

    @abstractmethod
    def _check_values(self, native):
        """Refuse (:class:`SettingError`) values of ``native`` the solver would refuse at
        setup, as far as the solver can tell without a problem."""

    # ---- the interface ---------------------------------------------------------------
    def setup(self, P: Any, q: Any, A: Any = None, l: Any = None, u: Any = None,
              lb: Any = None, ub: Any = None, soft: Any = None) -> None:
        """Take the problem once. ``P`` (n, n) dense or sparse, ``A`` (m, n) or None.

        ``soft`` (only where :attr:`takes_soft_rows`): ``(rows, linear, quadratic)``, the
        indices (k,) of rows of ``A`` that may leave [l, u], at the cost ``linear * s +
        quadratic * s**2`` for a distance s outside (each weight a float or (k,); linear
        >= 0, quadratic > 0): the problem with a slack s >= 0 per row, l - s <= A z <= u + s.

        Raises
        ------
        SolverUsageError
            Shapes that disagree, bounds that cross (l > u or lb > ub), ``soft`` on a back
            end that does not take soft rows or with weights out of their domain.
        NonFiniteDataError
            A non-finite entry of ``P``, ``A`` or ``q``, a NaN bound (``-inf``/``inf`` and
            beyond +-:data:`INF` mean none).
        SolverError
            The solver refuses the problem (OSQP: a ``P`` it cannot factorise).
        """
        q = np.asarray(q, dtype=float)
        n = q.shape[0]
        if P.shape != (n, n):
            raise SolverUsageError(f"P must have shape ({n}, {n}), got {P.shape}")
        if A is not None and A.shape[1:] != (n,):
            raise SolverUsageError(f"A must have shape (m, {n}), got {A.shape}")
        for name, M in (("P", P), ("A", A)):
            if M is not None and not np.isfinite(M.data if hasattr(M, "tocsc") else M).all():
                raise NonFiniteDataError(f"{self.name}: {name} must be finite")
        A = np.zeros((0, n)) if A is None else A
        m = A.shape[0]
        l, u = _bounds(l, m, -INF, "l"), _bounds(u, m, INF, "u")
        lb, ub = _bounds(lb, n, -INF, "lb"), _bounds(ub, n, INF, "ub")
        self._check_vectors(q, l, u, lb, ub)
        if np.any(l > u) or np.any(lb > ub):
            raise SolverUsageError(f"{self.name}: crossed bounds at setup (l > u or lb > ub)")
        self._soft = None if soft is None else self._checked_soft(soft, m)
        self.n, self.m = n, m
        self._problem = (P, q.copy(), A, l, u, lb, ub)  # (callers may reuse their q buffer)
        self._setup(P, q, A, l, u, lb, ub)
        self._keep_bounds()

    def _checked_soft(self, soft, m):
        """``soft`` of :meth:`setup` checked: (rows (k,) int, linear (k,), quadratic (k,))."""
        if not self.takes_soft_rows:
            raise SolverUsageError(f"{self.name}: takes no soft rows (add slack variables)")
        rows, linear, quadratic = soft
        rows = np.asarray(rows, dtype=int).ravel()
        linear = np.broadcast_to(np.asarray(linear, dtype=float), rows.shape).copy()
        quadratic = np.broadcast_to(np.asarray(quadratic, dtype=float), rows.shape).copy()
        if rows.size and (rows.min() < 0 or rows.max() >= m):
            raise SolverUsageError(f"{self.name}: soft rows must be indices of rows of A")
        if not (np.isfinite(linear).all() and np.isfinite(quadratic).all()
                and (linear >= 0).all() and (quadratic > 0).all()):
            raise SolverUsageError(f"{self.name}: soft weights must be finite, linear >= 0 "
                                   "and quadratic > 0")
        return rows, linear, quadratic

    def reset(self) -> None:
        """Forget every warm start: the solver is rebuilt as :meth:`setup` left it, with the
        vectors given there (``update`` those that changed before the next solve). After a
        reset the same problems give the same answers, bit for bit, as on a fresh back end.

        Raises
        ------
        SolverUsageError
            Before :meth:`setup`.
        """
        self._require_setup("reset")
        self._setup(*self._problem)
        self._keep_bounds()

    def spawn(self) -> QPBackend:
        """Another back end of this problem with these settings, as :meth:`reset` leaves this
        one: for an independent second user of the same problem (the matrices are shared,
        read-only; the solver's own state is new).

        Raises
        ------
        SolverUsageError
            Before :meth:`setup`.
        """
        self._require_setup("spawn")
        other = copy.copy(self)
        QPBackend.reset(other)  # (this class's reset, whatever a back end makes of its own)
        return other

    def update(self, q: Any = None, l: Any = None, u: Any = None, lb: Any = None,
               ub: Any = None) -> None:
        """Change the vectors of the problem; the matrices stay as set up.

        Raises
        ------
        SolverUsageError
            Before :meth:`setup`; a bound of another shape than at setup (nothing is
            changed then).
        NonFiniteDataError
            A non-finite ``q`` or a NaN bound (crossed bounds are no error: see :meth:`solve`).
        """
        if l is u is lb is ub is None and self.n is not None and not self._crossed:
            # the usual MPC step, q only: its checks inline (a call costs here)
            if q is not None and not np.isfinite(q).all():
                raise NonFiniteDataError(f"{self.name}: q must be finite")
            self._update(q, None, None, None, None)
            return
        self._require_setup("update")
        self._check_vectors(q, l, u, lb, ub)
        # Bounds change: keep them and test for a crossing. Crossed bounds never reach the
        # solver (OSQP refuses them silently, DAQP and ProxQP report "solved", DAQP's
        # workspace is broken afterwards); it keeps the last valid problem until they uncross.
        kept = self._kept
        given = {key: np.asarray(v, dtype=float)
                 for key, v in (("l", l), ("u", u), ("lb", lb), ("ub", ub)) if v is not None}
        for key, v in given.items():  # (all checked before any is kept)
            if v.shape != kept[key].shape:
                raise SolverUsageError(f"{self.name}: {key} must have shape "
                                       f"{kept[key].shape}, got {v.shape}")
        for key, v in given.items():
            kept[key][:] = v
        if l is not None or u is not None:  # (a pair not given has not changed)
            self._rows_cross = bool((kept["l"] > kept["u"]).any())
        if lb is not None or ub is not None:
            self._box_cross = bool((kept["lb"] > kept["ub"]).any())
        if self._rows_cross or self._box_cross:
            if q is not None:
                self._pending_q = np.array(q, dtype=float)
            self._crossed = True
        elif self._crossed:  # everything since the last valid update
            self._update(q if q is not None else self._pending_q, **kept)
            self._crossed, self._pending_q = False, None
        else:
            self._update(q, l, u, lb, ub)

    def _require_setup(self, call):
        if self.n is None:
            raise SolverUsageError(f"{self.name}: {call}() before setup()")

    def _keep_bounds(self):
        """Start keeping copies of the bounds, as set up, in ``_kept`` (see :meth:`update`):
        while they do not cross, the bounds of the problem the solver holds."""
        _, _, _, l, u, lb, ub = self._problem
        self._kept = {"l": l.copy(), "u": u.copy(), "lb": lb.copy(), "ub": ub.copy()}
        self._crossed, self._pending_q = False, None
        self._rows_cross = self._box_cross = False

    def _check_vectors(self, q, l, u, lb, ub):
        if q is not None and not _finite(q):
            raise NonFiniteDataError(f"{self.name}: q must be finite")
        for name, v in (("l", l), ("u", u), ("lb", lb), ("ub", ub)):
            # (the minimum is NaN with a NaN entry: one call, no temporary array)
            if v is not None and math.isnan(np.minimum.reduce(np.asarray(v, dtype=float),
                                                              axis=None, initial=math.inf)):
                raise NonFiniteDataError(f"{self.name}: {name} must not hold NaN")

    def warm_start(self, x: np.ndarray | None = None,  # noqa: B027 - a no-op unless a
                   y: np.ndarray | None = None) -> None:  # back end uses it
        """Start the next solve from primal ``x`` (n,) and, if given, dual ``y`` (m,)."""

    def solve(self) -> QPResult:
        """Solve the current problem and return a :class:`QPResult`.

        Raises
        ------
        SolverUsageError
            Before :meth:`setup`.
        """
        if self.n is None or self._crossed:
            self._require_setup("solve")
            return QPResult(np.full(self.n, np.nan), Status.INFEASIBLE, 0, 0.0, "crossed bounds")
        t0 = time.perf_counter()
        x, raw, iterations = self._solve()
        elapsed = time.perf_counter() - t0
        status = self.STATUS_MAP.get(raw, Status.ERROR)  # (map_status, inline)
        if x is None or (status.ok and not np.isfinite(x).all()):
            x, status = np.full(self.n, np.nan), Status.ERROR if status.ok else status
        return QPResult(x, status, int(iterations), elapsed, raw)

    # ---- for subclasses ----------------------------------------------------------------
    def _translated(self):
        """The generic settings given, under the solver's names (:attr:`generic_names`; a
        ``time_limit`` it has no name for is left out), then the native settings."""
        tols, iter_name, time_name = self.generic_names
        settings = dict.fromkeys(tols, self.tol) if self.tol is not None else {}
        if self.max_iter is not None:
            settings[iter_name] = self.max_iter
        if self.time_limit is not None and time_name is not None:
            settings[time_name] = self.time_limit
        return {**settings, **self.native}

    def _capped_solve(self, run, max_iter_status):
        """One solve of a solver without a time limit of its own, bounded by ``time_limit``
        from the first solve on.

        ``run(cap)`` solves under the iteration cap ``cap`` and returns (x, native status,
        iterations, iterations the cap counts). Without ``time_limit``: one run under the plain
        cap ``_cap``. With it: runs under caps of as many iterations as fit in the time left
        at the slowest pace (seconds per counted iteration) seen in runs of more than one
        iteration, until one ends otherwise than at its cap, the time is spent or the caps
        add up to ``_cap``. While no pace is known (the first solve) a run of one iteration
        measures it (its setup included, so it errs long), so that no solve runs unbounded;
        the next run goes on from its result where the solver keeps it (ProxQP), else starts
        afresh. A solve stopped before its caps add up to ``_cap`` reports ``"time_limit"``.
        A solve takes at least one iteration, however short the limit.
        """
        if self.time_limit is None:
            x, status, iterations, _ = run(self._cap)
            return x, status, iterations
        t0 = time.perf_counter()
        pace = self._pace
        used = iterations = 0  # the caps so far, the iterations so far
        while True:
            left = self.time_limit - (time.perf_counter() - t0)
            cap = min(self._cap - used, int(left / pace)) if pace else 1
            if cap < 1 and used:
                break
            cap = max(1, cap)
            t1 = time.perf_counter()
            x, status, more, counted = run(cap)
            run_pace = (time.perf_counter() - t1) / max(1, counted)
            used, iterations = used + cap, iterations + more
            if cap > 1:
                self._pace = max(self._pace, run_pace)
            pace = self._pace or run_pace
            if status != max_iter_status or used >= self._cap:
                break
        if status == max_iter_status and used < self._cap:
            status = "time_limit"
        return x, status, iterations

    def _split_rows(self, A, l, u, lb, ub):
        """``(A_eq, b, A_in, l_in, u_in, lb, ub)`` for a solver with equality and inequality
        blocks and infinite absent bounds (PIQP, ProxQP); ``_eq`` keeps the mask ``l == u``."""
        eq = self._eq = l == u
        bounds = (with_inf(l[~eq]), with_inf(u[~eq]), with_inf(lb), with_inf(ub))
        return (A[eq], l[eq], A[~eq], *bounds)

    def _split_update(self, names, q, l, u, lb, ub):
        """The vectors that are not None of an update of a problem split by :meth:`_split_rows`,
        under ``names``: the solver's names of (q, b, l_in, u_in, lb, ub)."""
        eq = self._eq
        new = (
            None if q is None else np.asarray(q, dtype=float),
            None if l is None else l[eq],
            None if l is None else with_inf(l[~eq]),
            None if u is None else with_inf(u[~eq]),
            None if lb is None else with_inf(lb),
            None if ub is None else with_inf(ub),
        )
        return {name: v for name, v in zip(names, new) if v is not None}

    @abstractmethod
    def _setup(self, P, q, A, l, u, lb, ub):
        """Build the solver's workspace; ``A`` is (m, n), (0, n) for none, the bounds are
        float arrays with +-INF."""

    @abstractmethod
    def _update(self, q, l, u, lb, ub):
        """Change the vectors that are not None."""

    @abstractmethod
    def _solve(self):
        """Return (x or None, native status, iterations)."""


def _finite(v):
    """Whether every entry of the vector ``v`` is finite. (Not by one product, v . v or v . 0:
    that warns for a huge or a non-finite entry, which a solver's input may well have.)"""
    return bool(np.isfinite(v).all())


def _positive_real(value, name, backend):
    """``value`` (None, or a real number, finite, > 0) as a float."""
    if value is None:
        return None
    ok = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    try:
        ok = ok and math.isfinite(value) and value > 0
    except OverflowError:  # an int beyond the floats
        ok = False
    if not ok:
        raise SettingError(f"{backend}: {name} must be a finite real number > 0, got "
                           f"{brief(value)}")
    return float(value)


def _iteration_cap(value, backend):
    """``value`` (None, or an integer in [1, MAX_ITER_LIMIT]) as an int."""
    if value is None:
        return None
    if (not isinstance(value, numbers.Integral) or isinstance(value, (bool, np.bool_))
            or not 1 <= value <= MAX_ITER_LIMIT):
        raise SettingError(f"{backend}: max_iter must be an integer in [1, 2**31 - 1], got "
                           f"{brief(value)}")
    return int(value)


def brief(value: Any) -> str:
    """``value`` for a one-line message: a huge integer by its size, else cut to 40."""
    if isinstance(value, numbers.Integral) and abs(int(value)) >= 10**20:
        return f"an integer of {int(value).bit_length()} bits"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _unknown(backend, key, known):
    """The message for a setting ``key`` that ``backend`` does not know."""
    names = sorted(known)
    close = difflib.get_close_matches(str(key), [*GENERIC_SETTINGS, *names], n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return (f"{backend}: unknown setting {brief(key)}{hint}; known: "
            f"{', '.join(GENERIC_SETTINGS)} and the solver's {', '.join(names)}")


def try_settings(backend: str, target: Any, native: dict[str, Any]) -> None:
    """Set each of ``native`` on the solver's settings object ``target`` (a scratch one),
    so that a value of the wrong type is refused at construction with a one-line
    :class:`SettingError` rather than at setup with the binding's own message."""
    for key, value in native.items():
        default = getattr(target, key, None)
        try:
            setattr(target, key, value)
        except (TypeError, ValueError, AttributeError, OverflowError) as exc:
            raise refused(backend, key, value, default) from exc


def refused(backend: str, key: str, value: Any, default: Any) -> SettingError:
    """The :class:`SettingError` for a value of the setting ``key`` that the solver refuses."""
    return SettingError(f"{backend}: setting {key} = {brief(value)} refused by the solver; its "
                        f"default is {brief(default)} ({type(default).__name__})")


def public_attributes(obj: Any) -> set[str]:
    """The names of the public, non-callable attributes of a settings object."""
    return {a for a in dir(obj) if not a.startswith("_") and not callable(getattr(obj, a))}


def _bounds(v, n, default, name):
    if v is None:
        return np.full(n, default)
    v = np.clip(np.asarray(v, dtype=float), -INF, INF)
    if v.shape != (n,):
        raise SolverUsageError(f"{name} must have shape ({n},), got {v.shape}")
    return v


def with_inf(v: Any) -> np.ndarray:
    """A float copy of ``v`` with the +-1e30 "no bound" sentinel turned into +-inf, for the
    solvers (ProxQP, PIQP, qpsolvers) that read infinities as absent bounds and would
    otherwise let the huge finite values into their preconditioning."""
    v = np.array(v, dtype=float)
    v[np.abs(v) >= 1e30] *= np.inf
    return v


def dense(M: Any) -> np.ndarray:
    """``M`` as a C-contiguous float ndarray (sparse matrices are densified)."""
    if hasattr(M, "toarray"):
        M = M.toarray()
    return np.ascontiguousarray(M, dtype=float)
