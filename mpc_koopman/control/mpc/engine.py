"""The MPC engine: what every MPC formulation runs in, made once.

:class:`MPCEngine` is the base of :class:`~mpc_koopman.control.mpc.MPC` (the condensed,
sparse and cvxpy forms of an affine model), :class:`~mpc_koopman.control.mpc.lifted.LiftedMPC`
(those forms on a lifted model) and :class:`~mpc_koopman.control.mpc.ltv.RelinearizedMPC`
(the time-varying form of a nonlinear model). A subclass checks its model and arguments,
builds one :class:`~mpc_koopman.control.mpc.formulation.Formulation` and says what the steady
input at a reference is (:meth:`MPCEngine._steady_input`); the engine owns the rest:

- the back end: :func:`make_backend` is the one ``solvers.get`` of a controller (a name not
  installed: :class:`UnknownSolverError`); the formulation sets it up once and updates its
  vectors, or sets the same object up again when its matrices change (:func:`install`);
  ``spawn`` gives a copy its own (``QPBackend.spawn``);
- the warm start: the formulation's ``shift()`` of the last solution, forgotten after a
  fallback (``forget()``);
- the fallback chain: the fallback controller's input, else (none given, non-finite, an
  ``ArithmeticError``) the steady input, clipped to the box; ``status`` says why, and
  ``fallback_counts`` counts by status;
- the input box (an answer within :data:`BOX_TOL` of it is clipped onto it, one beyond it
  is an ``ERROR``) and the optional state box (the formulation's rows);
- the state limit: a state entry beyond :data:`STATE_LIMIT` is not handed to a solver
  (``STATE_LIMIT``);
- the time budget: the back end's time limit, and a call that still takes longer is
  discarded (``TIME_LIMIT``).
"""

from __future__ import annotations

import copy
import time
from typing import Any

import numpy as np

import solvers
from mpc_koopman.control.mpc.formulation import Formulation
from mpc_koopman.core.errors import ArgumentError, UnknownNameError
from mpc_koopman.core.validation import as_array, as_vector, check_box, check_scalar
from solvers import Status

__all__ = ["MPCEngine", "UnknownSolverError", "make_backend", "require_solver", "install",
           "check_time_budget",
           "check_fallback", "over_budget", "STATE_LIMIT", "BOX_TOL"]

#: Largest magnitude of a state entry (and of a reference entry) that an MPC's ``control``
#: hands to a QP solver, in the model's units. Beyond it: the fallback, status ``STATE_LIMIT``.
STATE_LIMIT = 1e8
#: How far a solver's first input may leave the input box, relative to max(1, |bound|), and
#: still be taken (clipped onto the box); ADMM solvers at their default tolerance stay well
#: within it, a wrong answer does not.
BOX_TOL = 1e-3


class UnknownSolverError(UnknownNameError, solvers.SolverNotFound):
    """A solver name not installed: an UnknownNameError (KeyError), a SolverNotFound."""


def require_solver(solver: str) -> None:
    """Refuse a solver name that is not installed, as :func:`make_backend` would, without
    building a back end (a configuration checked at entry, before any work).

    Raises
    ------
    UnknownSolverError
        ``solver`` is not installed (the message lists those that are).
    TypeError
        ``solver`` is not a str.
    """
    try:
        solvers.require(solver)
    except solvers.SolverNotFound as exc:
        raise UnknownSolverError(str(exc)) from exc


def make_backend(solver: str, solver_options: dict[str, Any] | None = None,
                 time_budget: float | None = None) -> solvers.base.QPBackend:
    """The back end ``solver`` (not yet set up) with its settings checked: the one place a
    controller or a gate of the toolkit gets a back end (and learns that it is not installed).

    Parameters
    ----------
    solver : str
        A name of :func:`solvers.available`.
    solver_options : dict, optional
        ``tol``, ``max_iter``, ``time_limit`` or the solver's own settings.
    time_budget : float, optional
        Seconds per call: the back end's ``time_limit`` unless ``solver_options`` gives one.

    Raises
    ------
    UnknownSolverError
        ``solver`` is not installed (the message lists those that are).
    TypeError
        ``solver`` not a str, ``solver_options`` not a dict.
    ArgumentError
        A setting the solver refuses, or a key that is not a str.
    """
    if solver_options is not None and not isinstance(solver_options, dict):
        raise TypeError(f"solver_options must be a dict, got {type(solver_options).__name__}")
    options = dict(solver_options or {})
    for key in options:
        if not isinstance(key, str):
            raise ArgumentError(f"solver_options keys must be setting names (str), got "
                                f"{key!r:.40}")
    if time_budget is not None:
        options.setdefault("time_limit", time_budget)
    try:
        return solvers.get(solver, **options)
    except solvers.SolverNotFound as exc:
        raise UnknownSolverError(str(exc)) from exc
    except solvers.SettingError as exc:
        raise ArgumentError(f"solver_options: {exc}") from exc


def install(backend: solvers.base.QPBackend, P: Any, vectors: dict[str, Any], A: Any = None,
            soft: Any = None, new_matrices: bool = False) -> None:
    """Hand a QP to ``backend``: set it up on first use or when the matrices are new
    (``new_matrices``: the same back end object, set up again), else update only the vectors
    (``q``, ``l``, ``u``, ``lb``, ``ub`` of ``vectors``), which keeps its warm start."""
    if backend.n is None or new_matrices:
        backend.setup(P, A=A, soft=soft, **vectors)
    else:
        backend.update(**vectors)


def batch_systems(rows: Any, k: int) -> list[int]:
    """The systems (k,) of a batch's k rows: ``rows`` (k distinct ints >= 0), or 0..k-1.

    Raises ArgumentError otherwise."""
    if rows is None:
        return list(range(k))
    systems = np.asarray(rows)
    if (systems.shape != (k,) or (k and systems.dtype.kind not in "iu")
            or (k and systems.min() < 0) or len(set(systems.tolist())) != k):
        raise ArgumentError(f"rows must be {k} distinct indices >= 0, got {rows!r:.60}")
    return [int(i) for i in systems.tolist()]


def check_time_budget(time_budget: object) -> float | None:
    """``time_budget`` as seconds (finite, > 0), or None; raises ArgumentError."""
    if time_budget is None:
        return None
    return float(check_scalar(time_budget, "time_budget", low=0.0, low_inclusive=False))


def check_fallback(fallback: object) -> None:
    """Refuse (TypeError) a fallback without a ``control(x, x_ref)`` method."""
    if fallback is not None and not callable(getattr(fallback, "control", None)):
        raise TypeError("fallback must have a control(x, x_ref) method, got "
                        f"{type(fallback).__name__}")


def over_budget(t0: float, time_budget: float | None) -> bool:
    """Whether the call that began at ``t0`` (``time.perf_counter()``) took longer than
    ``time_budget`` seconds (never without one)."""
    return time_budget is not None and time.perf_counter() - t0 > time_budget


class MPCEngine:
    """The shared part of every MPC (module docstring). A subclass's ``__init__`` checks its
    arguments, sets ``model``, ``N``, ``du_max``, ``time_budget``, ``fallback``, calls
    :meth:`_set_box` and, with its formulation built, :meth:`_start`; it defines
    :meth:`_steady_input`.

    Attributes
    ----------
    status : solvers.Status or None
        Of the last call (None before the first): ``SOLVED``, ``SOLVED_INACCURATE``, or why
        the fallback acted (docs/mpc.md), ``STATE_LIMIT`` for a state beyond the limit.
    used_fallback : bool
    iterations : int
        Solver iterations of the last call (0 when no solver was called; -1 unknown).
    solve_time : float
        Seconds spent in the last ``control`` call.
    u_plan, x_plan, slack, max_slack
        The last plan (properties; None after a fallback).
    fallback_counts : dict
        Status -> number of fallback calls since construction or ``reset``.
    n_calls : int
    formulation : Formulation
    copies : list
        The spawned copies that :meth:`control_batch` runs, one per row.
    """

    model: Any
    N: int
    u_min: np.ndarray
    u_max: np.ndarray
    du_max: np.ndarray | None
    time_budget: float | None
    fallback: Any
    formulation: Formulation
    status: Status | None
    fallback_counts: dict[Status | None, int]
    _plan: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    _u_prev: np.ndarray | None
    _ref_list: list[float]
    _u_ss: np.ndarray

    # ---- for subclasses ----------------------------------------------------------------
    def _set_limits(self, u_min: Any, u_max: Any, x_min: Any, x_max: Any, du_max: Any,
                    slack_weight: float, nx: int, nu: int
                    ) -> tuple[np.ndarray, np.ndarray, int, float]:
        """Check and keep the limits every form shares: the input box ``u_min``/``u_max``,
        the optional state box ``x_min``/``x_max`` (None: free) and rate limit ``du_max``
        (> 0), and the slack weight (> 0). Returns the state box with open sides as +-inf
        (nx,) each, the number of bounded states and the slack weight."""
        self.u_min, self.u_max = check_box(u_min, u_max, "u", nu)
        x_lo, x_hi = check_box(-np.inf if x_min is None else x_min,
                               np.inf if x_max is None else x_max, "x", nx)
        self.x_min = None if x_min is None else x_lo
        self.x_max = None if x_max is None else x_hi
        n_bounded = int(np.count_nonzero(np.isfinite(x_lo) | np.isfinite(x_hi)))
        self.du_max = None if du_max is None else as_vector(du_max, "du_max", nu)
        if self.du_max is not None and np.any(self.du_max <= 0):
            raise ArgumentError(f"du_max must be > 0, got {self.du_max}")
        weight = float(check_scalar(slack_weight, "slack_weight", low=0.0, low_inclusive=False))
        return x_lo, x_hi, n_bounded, weight

    def _set_box(self, nx: int, nu: int) -> None:
        """The state's shape (nx,) and the box tolerances of :meth:`_in_box`: answers within
        BOX_TOL of the box are taken (and clipped), as lists for speed; an open side is the
        largest float, so that an infinite answer is not within it."""
        self._x_shape, self._nu = (nx,), nu
        slack = BOX_TOL * np.maximum(1.0, np.abs(np.concatenate([self.u_min, self.u_max])))
        big = np.finfo(float).max
        self._lo_tol = np.maximum(self.u_min - slack[:nu], -big).tolist()
        self._hi_tol = np.minimum(self.u_max + slack[nu:], big).tolist()
        self._box = list(zip(np.maximum(self.u_min, -big).tolist(),
                             np.minimum(self.u_max, big).tolist()))

    def _start(self, formulation: Formulation) -> None:
        """Take ``formulation`` and set the reference of construction (x_ref = 0)."""
        self.formulation = formulation
        self.copies: list[Any] = []
        self._x_ref: np.ndarray | None = None
        self._kept = False  # reset() installed the kept reference, no call since
        self._set_reference(np.zeros(self._x_shape[0]))
        self._reset_state()

    def _steady_input(self, x_ref: np.ndarray) -> np.ndarray:
        """The steady input (nu,) at the reference ``x_ref`` (nx,): what the cost's inputs are
        measured from and the last resort of the fallback."""
        raise NotImplementedError

    # ---- the controller interface ------------------------------------------------------
    def reset(self) -> None:
        """A new episode: no previous input, plan, counts or warm start, the :attr:`copies`
        reset: the answers are then bit for bit a fresh controller's (a resumed study's
        trials). The reference is kept, installed again in the reset back end, so that a
        trial's first call towards the same goal pays for no reference change, as a fresh
        controller's pays for one. On a back end whose updates are not exact (OSQP, PIQP:
        ``QPBackend.updates_exactly``), a reference other than construction's (x_ref = 0)
        is installed over the state of construction, and a first call towards yet another
        goal takes that state again first."""
        self._reset_state()
        goal = self._x_ref
        assert goal is not None  # (set at construction)
        if self.formulation.updates_exactly:
            self.formulation.reset()
            self._install_reference(goal)
        else:
            self._restart()
            self._kept = any(goal.tolist())
            if self._kept:
                self._install_reference(goal)
        for other in self.copies:
            other.reset()

    def spawn(self) -> MPCEngine:
        """A controller of the same problem (the matrices shared, so much cheaper than a
        build) with its own memory and back end, as :meth:`reset` leaves one: one per trial
        in flight."""
        other = copy.copy(self)
        other.fallback = copy.copy(self.fallback)
        other.formulation, other.copies = self.formulation.spawn(), []
        other.reset()
        return other

    def _reset_state(self) -> None:
        self._u_prev = self._plan = None
        self.status, self.used_fallback = None, False
        self.iterations, self.solve_time, self.n_calls = 0, 0.0, 0
        self.fallback_counts = {}
        if hasattr(self.fallback, "reset"):
            self.fallback.reset()

    def control(self, x: Any, x_ref: Any) -> np.ndarray:
        """u (nu,), the first input of the optimal plan from the finite state ``x`` (nx,)
        towards ``x_ref`` (nx,, entries within :data:`STATE_LIMIT`): always finite and inside
        [u_min, u_max], the fallback's when the solve failed or was not tried (``status``
        says why; a state entry beyond :data:`STATE_LIMIT` is not handed to a solver).

        Raises
        ------
        DimensionError, ArgumentError
            ``x`` or ``x_ref`` of the wrong shape, not numeric, not finite; ``x_ref`` beyond
            the limit.
        """
        t0 = time.perf_counter()
        if not (type(x) is np.ndarray and x.dtype == np.float64 and x.shape == self._x_shape):
            x = as_array(x, "x", shape=self._x_shape, finite=False)  # finite: checked below
        self._set_reference(x_ref)
        self._kept = False
        in_range = all(-STATE_LIMIT <= v <= STATE_LIMIT for v in x.tolist())  # False for NaN
        if not in_range and not np.isfinite(x).all():
            raise ArgumentError(f"x must be finite, got {x}")
        self.n_calls += 1
        self._plan = u = None
        if in_range:
            form = self.formulation
            if self.du_max is None:
                form.update(x)
            else:
                form.update(x, *self._first_rate())
            status, iterations = form.solve()
            if status.ok:
                status, u = self._in_box(status, form.first_input())
        else:
            status, iterations = Status.STATE_LIMIT, 0
        if u is not None and self.time_budget is not None:
            if time.perf_counter() - t0 > self.time_budget:
                status, u = Status.TIME_LIMIT, None
        self.status, self.iterations = status, iterations
        self.used_fallback = u is None
        if u is None:
            u = self._fallback(x)
        self._u_prev = u
        self.solve_time = time.perf_counter() - t0
        return u

    #: ``control_batch`` and ``applied_batch`` take ``rows`` (the systems the rows are).
    batch_rows = True

    def control_batch(self, X: Any, x_ref: Any, rows: Any = None) -> np.ndarray:
        """First inputs U (k, nu) for the finite states X (k, nx), k >= 0: row j from the
        ``rows[j]``-th of :attr:`copies` (default: row j from the j-th; spawned on first
        use; :meth:`reset` resets them), so system i of successive calls is one closed loop,
        bit for bit, whatever the other rows do, also when only some systems are asked
        about (a mode's, the finite ones); its status is ``copies[i].status``. This
        controller's own state is left.

        Raises
        ------
        DimensionError, ArgumentError
            As :meth:`control`, and ``X`` not (k, nx) or not finite (before any row),
            ``rows`` not k distinct indices >= 0.
        """
        X = as_array(X, "X", shape=(None, self._x_shape[0]))
        systems = batch_systems(rows, len(X))
        while len(self.copies) <= (max(systems) if systems else -1):
            self.copies.append(self.spawn())
        U = np.empty((len(X), self._nu))
        for j, (i, x) in enumerate(zip(systems, X)):
            U[j] = self.copies[i].control(x, x_ref)
        return U

    # ---- internals ---------------------------------------------------------------------
    def _in_box(self, status: Status, u: np.ndarray) -> tuple[Status, np.ndarray | None]:
        """(status, u clipped onto the box) for a solver's first input ``u`` (nu,) within
        :data:`BOX_TOL` of the box; (``NON_FINITE`` or ``ERROR``, None) otherwise."""
        values = u.tolist()
        if all(lo <= v <= hi for v, (lo, hi) in zip(values, self._box)):  # (the usual case)
            return status, u
        if all(lo <= v <= hi for v, lo, hi in zip(values, self._lo_tol, self._hi_tol)):
            return status, np.minimum(np.maximum(u, self.u_min, out=u), self.u_max, out=u)
        return (Status.ERROR if np.isfinite(u).all() else Status.NON_FINITE), None

    def _set_reference(self, x_ref: Any) -> None:
        """Recompute what depends on the reference, when it changed (compared as a list
        first: the cheap test of an unchanged reference)."""
        if self._x_ref is not None and (
                (x_ref.tolist() if isinstance(x_ref, np.ndarray) else x_ref) == self._ref_list
                or np.array_equal(self._x_ref, x_ref)):
            return
        x_ref = as_array(x_ref, "x_ref", shape=self._x_shape)
        if np.abs(x_ref).max() > STATE_LIMIT:
            raise ArgumentError(f"x_ref must have entries within +-{STATE_LIMIT:g} "
                                f"(mpc_koopman.control.mpc.STATE_LIMIT), got {x_ref}")
        if self._kept:  # reset kept another goal: first the state of construction
            self._kept = False
            self._restart()
            if not any(x_ref.tolist()):
                return
        self._install_reference(x_ref)

    def _restart(self) -> None:
        """The formulation at the reference of construction (x_ref = 0), its back end reset:
        a fresh controller's state (the vectors the formulation's own, not a spawned copy's
        shared ones)."""
        self._install_reference(np.zeros(self._x_shape[0]))
        self.formulation.reset()

    def _install_reference(self, x_ref: np.ndarray) -> None:
        """Take the reference ``x_ref`` (nx,): its steady input, the formulation's vectors."""
        self._x_ref, self._ref_list = x_ref.copy(), x_ref.tolist()
        self._u_ss = self._steady_input(self._x_ref)
        self.formulation.set_reference(self._x_ref, self._u_ss)

    def _first_rate(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(previous input, its rate bound) of the first step (None, None without a limit);
        with none yet, the box's width (1e6 if open) about the clipped steady input."""
        if self.du_max is None:
            return None, None
        if self._u_prev is not None:
            return self._u_prev, self.du_max
        span = np.where(np.isfinite(self.u_max - self.u_min), self.u_max - self.u_min, 1e6)
        return np.clip(self._u_ss, self.u_min, self.u_max), span

    def _fallback(self, x: np.ndarray) -> np.ndarray:
        """The fallback's input at ``x`` (else the steady input), clipped to the box."""
        self.formulation.forget()
        self.fallback_counts[self.status] = self.fallback_counts.get(self.status, 0) + 1
        u = None
        if self.fallback is not None:
            try:
                u = np.asarray(self.fallback.control(x, self._x_ref), dtype=float)
            except ArithmeticError:  # e.g. the LQR's input infinite on an open side of the box
                u = None
        if u is None or u.shape != (self._nu,) or not np.isfinite(u).all():
            u = self._u_ss  # last resort, never NaN
        return np.clip(u, self.u_min, self.u_max)

    def _planned(self, i: int) -> np.ndarray | None:
        """Part ``i`` of the last plan (inputs, states, slacks), None after a fallback."""
        if self._plan is None and self.status is not None and not self.used_fallback:
            self._plan = self.formulation.plan()
        return None if self._plan is None else self._plan[i]

    @property
    def u_plan(self) -> np.ndarray | None:
        """Planned inputs (N, nu) of the last call, or None after a fallback."""
        return self._planned(0)

    @property
    def x_plan(self) -> np.ndarray | None:
        """Predicted states (N+1, nx) of the last call, x_plan[0] = x, or None."""
        return self._planned(1)

    @property
    def slack(self) -> np.ndarray:
        """Slacks (N, nb) of the soft state bounds in the last plan (empty without them)."""
        s = self._planned(2)
        return np.zeros((self.N, 0)) if s is None else s

    @property
    def max_slack(self) -> float:
        """Largest slack of the last plan (0.0 without soft state bounds)."""
        s = self.slack
        return float(s.max()) if s.size else 0.0
