"""The MPC controller: argument checks, the choice of formulation, statuses and fallbacks."""

import copy
import time

import numpy as np

import solvers
from mpc_koopman.control.lqr import LQRController, lqr
from mpc_koopman.control.mpc.condensed import CondensedQP
from mpc_koopman.control.mpc.formulation import MPCProblem, check_size
from mpc_koopman.control.mpc.sparse import SparseQP
from mpc_koopman.core.errors import ArgumentError, UnknownNameError
from mpc_koopman.core.validation import (
    as_array,
    as_vector,
    check_box,
    check_scalar,
    check_symmetric_psd,
)
from mpc_koopman.models.linear import LinearModel
from solvers import Status

__all__ = ["MPC", "UnknownSolverError", "STATE_LIMIT", "BOX_TOL", "FORMS"]

#: Largest magnitude of a state entry (and of a reference entry) that ``MPC.control`` hands
#: to a QP solver, in the model's units. Beyond it: the fallback, status ``STATE_LIMIT``.
STATE_LIMIT = 1e8
#: How far a solver's first input may leave the input box, relative to max(1, |bound|), and
#: still be taken (clipped onto the box); ADMM solvers at their default tolerance stay well
#: within it, a wrong answer does not.
BOX_TOL = 1e-3
#: The names ``MPC(..., form=)`` takes.
FORMS = ("auto", "condensed", "sparse", "cvxpy")


class UnknownSolverError(UnknownNameError, solvers.SolverNotFound):
    """A solver name not installed: an UnknownNameError (KeyError), a SolverNotFound."""


class MPC:
    """Constrained MPC; ``control(x, x_ref)`` returns the first input of the plan.

    Parameters
    ----------
    model : LinearModel
        x(t+1) = A x + B u + c.
    Q : array_like, (nx, nx)
        State weight, symmetric PSD.
    R : array_like, (nu, nu)
        Input weight, symmetric PD.
    horizon : int
        N >= 1 steps; with the sizes, within :func:`~mpc_koopman.control.mpc.check_size`'s limit.
    u_min, u_max : array_like, (nu,) or float
        Input box (always on): ``-inf`` in ``u_min`` / ``inf`` in ``u_max`` for an open
        side; NaN (and ``inf`` in ``u_min``, ``-inf`` in ``u_max``) refused.
    x_min, x_max : array_like, (nx,) or float, optional
        State box on x_1..x_N; ``-inf``/``inf`` entries leave a state free, as above.
    du_max : array_like, (nu,) or float, optional
        Rate limit per step, finite, > 0; the first step against the input of the previous
        call (none on the first call after construction or ``reset``).
    terminal : "dare", None or array_like (nx, nx)
        Terminal weight: the discrete Riccati solution (default), none, or a given matrix.
    solver : str
        A name of :func:`solvers.available`: every solve runs on ``solvers.get(solver)``.
    soft_state : bool
        State bounds as an exact penalty on slacks (never infeasible) or hard.
    slack_weight : float
        Linear slack weight: exact (the hard optimum when there is one) above the bounds'
        multipliers; a unit quadratic slack term keeps the QP strictly convex.
    time_budget : float, optional
        Seconds per call, finite, > 0: the back end's time limit (unless ``solver_options``
        gives ``time_limit``), and a solve that still takes longer is discarded (status
        ``TIME_LIMIT``).
    fallback : controller, optional
        With ``control(x, x_ref)``; default the clipped LQR. Its input is clipped to the box;
        a non-finite one (or an ``ArithmeticError``) gives the steady input, clipped.
    shortcut : bool
        The QP forms take a feasible unconstrained optimum without calling the back end.
    solver_options : dict, optional
        ``tol``, ``max_iter``, ``time_limit`` or the solver's own settings, checked against
        what the solver knows (see :class:`solvers.base.QPBackend`).
    form : {"auto", "condensed", "sparse", "cvxpy"}
        The formulation (docs/mpc.md); ``"auto"``: ``"cvxpy"`` on a cvxpy back end, else
        ``"condensed"`` without state bounds or on a back end that prefers a dense problem
        (``prefers_dense_form``: DAQP, qpsolvers' dense solvers), ``"sparse"`` otherwise.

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
    form, formulation : str, :class:`~mpc_koopman.control.mpc.formulation.Formulation`
    copies : list of MPC
        The spawned copies that :meth:`control_batch` runs, one per row.

    Raises
    ------
    TypeError
        ``model`` not a LinearModel, ``fallback`` without ``control``, ``solver`` not a str,
        ``solver_options`` not a dict.
    DimensionError
        A weight or a bound has the wrong shape.
    ArgumentError
        A weight not symmetric (semi)definite, ``horizon`` < 1, a bound NaN or crossed,
        ``du_max`` <= 0, ``terminal`` not understood, a setting the solver refuses, a
        problem too large (:func:`~mpc_koopman.control.mpc.check_size`), an unknown or impossible
        ``form`` (``"cvxpy"`` on a back end that is not cvxpy's).
    UnknownSolverError
        ``solver`` is not installed (the message lists those that are).

    Examples
    --------
    >>> import numpy as np
    >>> from mpc_koopman import LinearModel, MPC
    >>> m = LinearModel(A=[[1.0, 0.1], [0.0, 1.0]], B=[[0.0], [0.1]], dt=0.1)
    >>> mpc = MPC(m, Q=np.eye(2), R=np.eye(1), horizon=20, u_min=-1, u_max=1, solver="daqp")
    >>> u = mpc.control([1.0, 0.0], [0.0, 0.0])
    >>> str(mpc.status), mpc.form, mpc.u_plan.shape
    ('solved', 'condensed', (20, 1))
    """

    def __init__(self, model, Q, R, horizon, u_min, u_max, x_min=None, x_max=None,
                 du_max=None, terminal="dare", solver="cvxpy-osqp", soft_state=True,
                 slack_weight=1e3, time_budget=None, fallback=None, shortcut=True,
                 solver_options=None, form="auto"):
        # every argument is checked, and the size too, before anything is built
        if not isinstance(model, LinearModel):
            raise TypeError(f"model must be a LinearModel, got {type(model).__name__}")
        nx, nu = model.nx, model.nu
        self.model, self._x_shape = model, (nx,)
        self.N = N = check_scalar(horizon, "horizon", low=1, integer=True)
        self.u_min, self.u_max = check_box(u_min, u_max, "u", nu)
        x_lo, x_hi = check_box(-np.inf if x_min is None else x_min,
                               np.inf if x_max is None else x_max, "x", nx)
        self.x_min = None if x_min is None else x_lo
        self.x_max = None if x_max is None else x_hi
        n_bounded = int(np.count_nonzero(np.isfinite(x_lo) | np.isfinite(x_hi)))
        self.du_max = None if du_max is None else as_vector(du_max, "du_max", nu)
        if self.du_max is not None and np.any(self.du_max <= 0):
            raise ArgumentError(f"du_max must be > 0, got {self.du_max}")
        self.soft_state = bool(soft_state)
        slack_weight = float(check_scalar(slack_weight, "slack_weight", low=0.0,
                                          low_inclusive=False))
        if time_budget is not None:
            time_budget = float(check_scalar(time_budget, "time_budget", low=0.0,
                                             low_inclusive=False))
        self.time_budget = time_budget
        if fallback is not None and not callable(getattr(fallback, "control", None)):
            raise TypeError("fallback must have a control(x, x_ref) method, got "
                            f"{type(fallback).__name__}")
        backend = _backend(solver, solver_options, time_budget)
        form = _form_class(form, backend, n_bounded)
        self.form = form.name
        check_size(nx, nu, N, n_bounded=n_bounded, rate_limit=self.du_max is not None,
                   soft=self.soft_state, dense=backend.holds_dense,
                   sparse=None if self.form == "cvxpy" else self.form == "sparse",
                   soft_rows=backend.takes_soft_rows)  # None: by the bounds
        self.Q = check_symmetric_psd(as_array(Q, "Q", shape=(nx, nx)), "Q")
        self.R = check_symmetric_psd(as_array(R, "R", shape=(nu, nu)), "R", definite=True)
        self.P = self._terminal(terminal)
        if fallback is None:
            fallback = LQRController(model, self.Q, self.R, self.u_min, self.u_max)
        self.fallback = fallback
        self.solver, self.shortcut = solver, bool(shortcut)
        # answers within BOX_TOL of the box are taken (and clipped), as lists for speed; an
        # open side is the largest float, so that an infinite answer is not within it
        slack = BOX_TOL * np.maximum(1.0, np.abs(np.concatenate([self.u_min, self.u_max])))
        big = np.finfo(float).max
        self._lo_tol = np.maximum(self.u_min - slack[:nu], -big).tolist()
        self._hi_tol = np.minimum(self.u_max + slack[nu:], big).tolist()
        self._box = list(zip(np.maximum(self.u_min, -big).tolist(),
                             np.minimum(self.u_max, big).tolist()))
        problem = MPCProblem(model.A, model.B, model.c, self.Q, self.R, self.P, N,
                             self.u_min, self.u_max, x_lo, x_hi, self.du_max, self.soft_state,
                             slack_weight)
        self.formulation = (form(problem, backend) if form.name == "cvxpy"
                            else form(problem, backend, self.shortcut))
        self.copies = []
        self._x_ref = None
        self._set_reference(np.zeros(nx))
        self._reset_state()

    def _terminal(self, terminal):
        nx = self.model.nx
        if isinstance(terminal, str):
            if terminal != "dare":
                raise ArgumentError(f"terminal must be 'dare', None or an (nx, nx) matrix, "
                                    f"got {terminal!r}")
            return lqr(self.model.A, self.model.B, self.Q, self.R)[1]
        if terminal is None:
            return np.zeros((nx, nx))
        return check_symmetric_psd(as_array(terminal, "terminal", shape=(nx, nx)), "terminal")

    # ---- the controller interface ------------------------------------------------------
    def reset(self):
        """A new episode: no previous input, plan, counts or warm start, the :attr:`copies`
        reset: the answers are then bit for bit a fresh MPC's (a resumed study's trials)."""
        self._reset_state()
        self._x_ref = None
        self._set_reference(np.zeros(self.model.nx))  # the reference of construction
        self.formulation.reset()
        for other in self.copies:
            other.reset()

    def spawn(self):
        """A controller of the same problem (the matrices shared, so much cheaper than a
        build) with its own memory, as :meth:`reset` leaves one: one per trial in flight."""
        other = copy.copy(self)
        other.fallback = copy.copy(self.fallback)
        other.formulation, other.copies = self.formulation.spawn(), []
        other.reset()
        return other

    def _reset_state(self):
        self._u_prev = self._plan = None
        self.status, self.used_fallback = None, False
        self.iterations, self.solve_time, self.n_calls = 0, 0.0, 0
        self.fallback_counts = {}
        if hasattr(self.fallback, "reset"):
            self.fallback.reset()

    def control(self, x, x_ref):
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

    def control_batch(self, X, x_ref):
        """First inputs U (k, nu) for the finite states X (k, nx), k >= 0: row i from the
        i-th of :attr:`copies` (spawned on first use; :meth:`reset` resets them), so row i
        of successive calls is one system's closed loop, bit for bit, whatever the other
        rows do; its status is ``copies[i].status``. This controller's own state is left.

        Raises
        ------
        DimensionError, ArgumentError
            As :meth:`control`, and ``X`` not (k, nx) or not finite (before any row).
        """
        X = as_array(X, "X", shape=(None, self.model.nx))
        while len(self.copies) < len(X):
            self.copies.append(self.spawn())
        U = np.empty((len(X), self.model.nu))
        for i, x in enumerate(X):
            U[i] = self.copies[i].control(x, x_ref)
        return U

    # ---- internals ---------------------------------------------------------------------
    def _in_box(self, status, u):
        """(status, u clipped onto the box) for a solver's first input ``u`` (nu,) within
        :data:`BOX_TOL` of the box; (``NON_FINITE`` or ``ERROR``, None) otherwise."""
        values = u.tolist()
        if all(lo <= v <= hi for v, (lo, hi) in zip(values, self._box)):  # (the usual case)
            return status, u
        if all(lo <= v <= hi for v, lo, hi in zip(values, self._lo_tol, self._hi_tol)):
            return status, np.minimum(np.maximum(u, self.u_min, out=u), self.u_max, out=u)
        return (Status.ERROR if np.isfinite(u).all() else Status.NON_FINITE), None

    def _set_reference(self, x_ref):
        """Recompute what depends on the reference, when it changed (compared as a list
        first: the cheap test of an unchanged reference)."""
        if self._x_ref is not None and (
                (x_ref.tolist() if isinstance(x_ref, np.ndarray) else x_ref) == self._ref_list
                or np.array_equal(self._x_ref, x_ref)):
            return
        m = self.model
        x_ref = as_array(x_ref, "x_ref", shape=(m.nx,))
        if np.abs(x_ref).max() > STATE_LIMIT:
            raise ArgumentError(f"x_ref must have entries within +-{STATE_LIMIT:g} "
                                f"(mpc_koopman.control.mpc.STATE_LIMIT), got {x_ref}")
        self._x_ref, self._ref_list = x_ref.copy(), x_ref.tolist()
        self._u_ss = m.steady_input(self._x_ref)
        self.formulation.set_reference(self._x_ref, self._u_ss)

    def _first_rate(self):
        """(previous input, its rate bound) of the first step (None, None without a limit);
        with none yet, the box's width (1e6 if open) about the clipped steady input."""
        if self.du_max is None:
            return None, None
        if self._u_prev is not None:
            return self._u_prev, self.du_max
        span = np.where(np.isfinite(self.u_max - self.u_min), self.u_max - self.u_min, 1e6)
        return np.clip(self._u_ss, self.u_min, self.u_max), span

    def _fallback(self, x):
        """The fallback's input at ``x`` (else the steady input), clipped to the box."""
        self.formulation.forget()
        self.fallback_counts[self.status] = self.fallback_counts.get(self.status, 0) + 1
        try:
            u = np.asarray(self.fallback.control(x, self._x_ref), dtype=float)
        except ArithmeticError:  # e.g. the LQR's input infinite on an open side of the box
            u = None
        if u is None or u.shape != (self.model.nu,) or not np.isfinite(u).all():
            u = self._u_ss  # last resort, never NaN
        return np.clip(u, self.u_min, self.u_max)

    def _planned(self, i):
        """Part ``i`` of the last plan (inputs, states, slacks), None after a fallback."""
        if self._plan is None and self.status is not None and not self.used_fallback:
            self._plan = self.formulation.plan()
        return None if self._plan is None else self._plan[i]

    @property
    def u_plan(self):
        """Planned inputs (N, nu) of the last call, or None after a fallback."""
        return self._planned(0)

    @property
    def x_plan(self):
        """Predicted states (N+1, nx) of the last call, x_plan[0] = x, or None."""
        return self._planned(1)

    @property
    def slack(self):
        """Slacks (N, nb) of the soft state bounds in the last plan (empty without them)."""
        s = self._planned(2)
        return np.zeros((self.N, 0)) if s is None else s

    @property
    def max_slack(self):
        """Largest slack of the last plan (0.0 without soft state bounds)."""
        s = self.slack
        return float(s.max()) if s.size else 0.0


def _backend(solver, solver_options, time_budget):
    """The back end ``solver`` (not yet set up) with its settings checked."""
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


def _form_class(form, backend, n_bounded):
    """The class of the formulation ``form`` ("auto" resolved: the condensed QP, whose
    Hessian is dense, when no state is bounded or for a back end that prefers a dense
    problem, else the sparse one), its conditions checked."""
    if not isinstance(form, str) or form not in FORMS:
        raise ArgumentError(f"form must be one of {', '.join(map(repr, FORMS))}, got "
                            f"{form!r:.40}")
    if form == "auto":
        form = ("cvxpy" if backend.takes_cvxpy_problems
                else "sparse" if n_bounded and not backend.prefers_dense_form else "condensed")
    if form != "cvxpy":
        return {"condensed": CondensedQP, "sparse": SparseQP}[form]
    if not backend.takes_cvxpy_problems:
        raise ArgumentError(f"form 'cvxpy' needs a cvxpy back end (cvxpy-osqp, "
                            f"cvxpy-clarabel), got solver {backend.name!r}")
    from mpc_koopman.control.mpc.cvxpy_form import (
        CvxpyFormulation,  # cvxpy is slow to import: only when asked
    )

    return CvxpyFormulation
