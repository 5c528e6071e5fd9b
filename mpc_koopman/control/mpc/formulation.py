"""The problem every MPC formulation is built from, the size of its QP, the horizon limit,
the protocol the MPC engine (:class:`~mpc_koopman.control.mpc.engine.MPCEngine`) calls, and
the registry of formulations it looks a ``form`` up in (docs/mpc.md: the forms, when each
method is called, how to add one)."""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import check_scalar
from solvers import Status

__all__ = ["MPCProblem", "Formulation", "MAX_QP_BYTES", "MAX_HORIZON", "check_horizon",
           "check_size", "qp_sizes", "qp_bytes", "FORMULATIONS", "register_formulation",
           "formulation_class", "formulation_names"]

#: Largest horizon, in steps, of every horizon of the toolkit (an MPC of any formulation, the
#: safety filter's plan, a state gate's hold): :func:`check_horizon`. An MPC's horizon is
#: further bounded by the memory of its QP (:func:`check_size`).
MAX_HORIZON = 10_000


def check_horizon(horizon: object, name: str = "horizon") -> int:
    """``horizon`` as an int in [1, :data:`MAX_HORIZON`]; raises ArgumentError otherwise (the
    one horizon check of control/ and shared/)."""
    return int(check_scalar(horizon, name, low=1, high=MAX_HORIZON, integer=True))


@dataclass(frozen=True, eq=False)
class MPCProblem:
    """One MPC problem on x(t+1) = A x + B u + c, as the controller
    (:class:`~mpc_koopman.control.mpc.MPC`, ...) checked it: A (nx, nx), B (nx, nu), c (nx,);
    weights Q (nx, nx), R (nu, nu), terminal P (nx, nx); horizon N; boxes u_min, u_max (nu,)
    and x_min, x_max (nx,) on x_1..x_N (+-inf where open); rate limit du_max (nu,) or None;
    soft state bounds (slacks of linear weight slack_weight plus a unit quadratic term) or
    hard."""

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
    def bounded(self) -> np.ndarray:
        """Indices (nb,) of the states with a finite bound."""
        return np.flatnonzero(np.isfinite(self.x_min) | np.isfinite(self.x_max))


class Formulation(ABC):
    """An :class:`MPCProblem` (``problem``) in a form its back end (``backend``) solves;
    ``name`` is what ``form=name`` takes (its key in :data:`FORMULATIONS`), ``kind`` the
    model it is built on: ``"linear"`` (an affine model's A, B, c: ``MPC``, ``LiftedMPC``)
    or ``"time-varying"`` (a nonlinear model relinearised per call: ``RelinearizedMPC``)."""

    name = "abstract"
    kind = "linear"

    def __init__(self, problem: MPCProblem, backend: Any, *options: Any) -> None:
        self.problem, self.backend = problem, backend

    @abstractmethod
    def set_reference(self, x_ref: np.ndarray, u_ss: np.ndarray) -> None:
        """Fix what depends on x_ref (nx,) and its steady input u_ss (nu,), forget the
        solution; the first call sets the back end up."""

    @abstractmethod
    def update(self, x: np.ndarray, u_prev: np.ndarray | None = None,
               rate0: np.ndarray | None = None) -> None:
        """The vectors at state x (nx,); a rate limit holds |u_0 - u_prev| <= rate0 (nu,)."""

    @abstractmethod
    def solve(self) -> tuple[Status, int]:
        """(solvers.Status, iterations) of the problem of the last :meth:`update` (0
        iterations: no solver called; -1: the solver does not tell)."""

    @abstractmethod
    def first_input(self) -> np.ndarray:
        """u_0 (nu,) of the last solution (after a solve whose status is ok)."""

    @abstractmethod
    def plan(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Inputs (N, nu), states (N+1, nx) from x_0 = x, slacks (N, nb) of the solution."""

    def shift(self) -> np.ndarray | None:
        """The solution one step ahead (n,), a warm start's primal guess, or None."""
        return None

    @abstractmethod
    def forget(self) -> None:
        """No warm start from the last solution."""

    @abstractmethod
    def reset(self) -> None:
        """As constructed (after the reference of construction is set again)."""

    @property
    def updates_exactly(self) -> bool:
        """Whether its back end's updates are exact (``QPBackend.updates_exactly``): after
        :meth:`reset`, a reference installed over another is as if installed alone."""
        return bool(getattr(getattr(self, "backend", None), "updates_exactly", False))

    @abstractmethod
    def spawn(self) -> Formulation:
        """The problem with its own vectors and back end (set its reference, reset it)."""


#: Largest memory, in bytes, the QP of one MPC may need (1 GiB; see :func:`check_size`).
MAX_QP_BYTES = 2**30


def qp_sizes(nx: int, nu: int, N: int, n_bounded: int = 0, rate_limit: bool = False,
             soft: bool = True, sparse: bool | None = None,
             soft_rows: bool = False) -> tuple[int, int]:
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


def qp_bytes(nx: int, nu: int, N: int, n_bounded: int = 0, rate_limit: bool = False,
             soft: bool = True, dense: bool = True, sparse: bool | None = None,
             soft_rows: bool = False) -> int:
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


def check_size(nx: int, nu: int, horizon: int, *, n_bounded: int = 0, rate_limit: bool = False,
               soft: bool = True, dense: bool = True, sparse: bool | None = None,
               soft_rows: bool = False) -> int:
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
        A size out of its domain, an estimate above the limit (the message gives both and
        the largest horizon that fits), or a horizon above :data:`MAX_HORIZON`.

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
        check_horizon(horizon)  # (after the memory: its message says what fits)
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


#: The registry of formulations, what every MPC of the engine looks ``form=`` up in
#: (:func:`formulation_class`): name -> (kind, "module:Class"), imported on first use (cvxpy
#: is slow to import, and a form's module may import the engine), or a class registered at
#: run time (:func:`register_formulation`). A formulation of the toolkit is one line here.
FORMULATIONS: dict[str, type[Formulation] | tuple[str, str]] = {
    "condensed": ("linear", "mpc_koopman.control.mpc.condensed:CondensedQP"),
    "sparse": ("linear", "mpc_koopman.control.mpc.sparse:SparseQP"),
    "cvxpy": ("linear", "mpc_koopman.control.mpc.cvxpy_form:CvxpyFormulation"),
    "ltv": ("time-varying", "mpc_koopman.control.mpc.ltv:TimeVaryingQP"),
}


def register_formulation(cls: type[Formulation]) -> type[Formulation]:
    """Register a :class:`Formulation` subclass under its ``name`` (usable as a class
    decorator, for a formulation outside the toolkit): the one step that makes
    ``form=cls.name`` known to the MPC of its ``kind``."""
    if not (isinstance(cls, type) and issubclass(cls, Formulation)):
        raise TypeError(f"a formulation must be a Formulation subclass, got {cls!r}")
    FORMULATIONS[cls.name] = cls
    return cls


def _kind(entry: type[Formulation] | tuple[str, str]) -> str:
    return entry[0] if isinstance(entry, tuple) else entry.kind


def formulation_names(kind: str | None = None) -> list[str]:
    """The registered names (those of ``kind`` only, when given), sorted."""
    return sorted(n for n, e in FORMULATIONS.items() if kind is None or _kind(e) == kind)


def formulation_class(name: object, kind: str | None = None) -> type[Formulation]:
    """The class registered as ``name`` (imported on first use), of ``kind`` when given.

    Raises
    ------
    ArgumentError
        ``name`` not registered, or of another kind (the message lists those there are).
    """
    key = name if isinstance(name, str) else None
    entry = None if key is None else FORMULATIONS.get(key)
    if key is None or entry is None or (kind is not None and _kind(entry) != kind):
        known = ", ".join(map(repr, ["auto", *formulation_names(kind)]))
        raise ArgumentError(f"form must be one of {known}, got {name!r:.40}")
    if isinstance(entry, tuple):
        module, attr = entry[1].split(":")
        cls = getattr(importlib.import_module(module), attr)
        if cls.name != name or cls.kind != entry[0]:
            raise TypeError(f"FORMULATIONS[{name!r}]: {entry[1]} is named {cls.name!r}, of kind "
                            f"{cls.kind!r}")
        entry = FORMULATIONS[key] = cls
    return entry
