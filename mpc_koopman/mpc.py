"""Constrained finite-horizon MPC on an affine linear model, with any back end of :mod:`solvers`.

Problem solved at each call, for state x and reference x_ref (u_ss = the model's
steady-state input at x_ref, so gravity carried by ``c`` is compensated)::

    minimise    sum_{t=0}^{N-1} (x_t - x_ref)' Q (x_t - x_ref) + (u_t - u_ss)' R (u_t - u_ss)
                + (x_N - x_ref)' P (x_N - x_ref)  [+ slack_weight * sum(s) + sum(s**2)]
    subject to  x_0 = x,  x_{t+1} = A x_t + B u_t + c
                u_min <= u_t <= u_max
                x_min - s_t <= x_t <= x_max + s_t, s_t >= 0   (t = 1..N; s = 0 when hard)
                |u_t - u_{t-1}| <= du_max                      (u_{-1}: the last input given)

The ``"cvxpy-*"`` solvers solve the reference formulation of :mod:`mpc_koopman.mpc_cvxpy`;
every other name gets the QP of :mod:`mpc_koopman.qp_build` (condensed without state bounds,
sparse with them) set up once in a :mod:`solvers` back end. Before calling the back end the
unconstrained optimum, one matrix-vector product, is checked against the constraints; when it
is feasible it is the solution and the back end is not called.
"""

import copy
import time

import numpy as np

import solvers
from solvers import Status

from ._validation import as_array, as_vector, check_scalar, check_symmetric_psd
from .errors import ArgumentError, DimensionError
from .linear_model import LinearModel
from .lqr import LQRController, lqr
from .qp_build import MPCQP

__all__ = ["MPC"]

_CVXPY = {"cvxpy-osqp": "OSQP", "cvxpy-clarabel": "CLARABEL"}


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
        N >= 1 steps.
    u_min, u_max : array_like, (nu,) or float
        Input box (always on; +-inf for an open side).
    x_min, x_max : array_like, (nx,) or float, optional
        State box on x_1..x_N; +-inf entries leave a state free.
    du_max : array_like, (nu,) or float, optional
        Rate limit per step, > 0. The first step is measured against the input returned by
        the previous call (not limited on the first call after construction or ``reset``).
    terminal : "dare", None or array_like (nx, nx)
        Terminal weight: the discrete Riccati solution (default), none, or a given matrix.
    solver : str
        A name of :func:`solvers.available`.
    soft_state : bool
        State bounds as an exact penalty on slacks (never infeasible) or hard.
    slack_weight : float
        Linear slack weight; exact (the hard optimum when that exists) once it exceeds the
        bounds' multipliers. A unit quadratic slack term keeps the QP strictly convex.
    time_budget : float, optional
        Seconds per call; a solve that takes longer is discarded (status ``"time_limit"``).
    fallback : controller, optional
        Object with ``control(x, x_ref)``; default the clipped LQR of the same weights.
    shortcut : bool
        Return the unconstrained optimum without calling the back end when it is feasible.
    solver_options : dict, optional
        ``tol``, ``max_iter`` or native settings for the back end.

    Attributes
    ----------
    status : str
        Last call: ``"solved"``/``"solved_inaccurate"``, or why the fallback acted:
        ``"infeasible"``, ``"unbounded"``, ``"max_iter"``, ``"time_limit"``, ``"error"``,
        ``"non_finite"``.
    used_fallback : bool
    iterations : int
        Solver iterations of the last call (0 when the shortcut applied; -1 unknown).
    solve_time : float
        Seconds spent in the last ``control`` call.
    u_plan : ndarray (N, nu) or None
        Planned inputs of the last call (None when the fallback acted).
    x_plan : ndarray (N+1, nx) or None
        Predicted states, x_plan[0] = x.
    slack : ndarray (N, nb)
        Slacks of the soft state bounds (nb bounded states; empty without them).
    max_slack : float
    fallback_counts : dict
        Reason -> number of calls since construction or ``reset``.
    n_calls : int
    form : {"condensed", "sparse", "cvxpy"}

    Raises
    ------
    TypeError
        ``model`` is not a LinearModel or ``fallback`` has no ``control``.
    DimensionError
        A weight or a bound has the wrong shape.
    ArgumentError
        A weight is not symmetric (semi)definite, ``horizon`` < 1, a bound pair is crossed,
        ``du_max`` <= 0, ``terminal`` is not understood.
    solvers.SolverNotFound
        ``solver`` is not installed.

    Examples
    --------
    >>> import numpy as np
    >>> from mpc_koopman import LinearModel, MPC
    >>> m = LinearModel(A=[[1.0, 0.1], [0.0, 1.0]], B=[[0.0], [0.1]], dt=0.1)
    >>> mpc = MPC(m, Q=np.eye(2), R=np.eye(1), horizon=20, u_min=-1, u_max=1, solver="daqp")
    >>> u = mpc.control([1.0, 0.0], [0.0, 0.0])
    >>> mpc.status, mpc.u_plan.shape
    ('solved', (20, 1))
    """

    def __init__(self, model, Q, R, horizon, u_min, u_max, x_min=None, x_max=None,
                 du_max=None, terminal="dare", solver="cvxpy-osqp", soft_state=True,
                 slack_weight=1e3, time_budget=None, fallback=None, shortcut=True,
                 solver_options=None):
        if not isinstance(model, LinearModel):
            raise TypeError(f"model must be a LinearModel, got {type(model).__name__}")
        nx, nu = model.nx, model.nu
        self.model = model
        self.Q = check_symmetric_psd(as_array(Q, "Q", shape=(nx, nx)), "Q")
        self.R = check_symmetric_psd(as_array(R, "R", shape=(nu, nu)), "R", definite=True)
        self.N = N = check_scalar(horizon, "horizon", low=1, integer=True)
        self.u_min = as_vector(u_min, "u_min", nu, finite=False)
        self.u_max = as_vector(u_max, "u_max", nu, finite=False)
        _check_box(self.u_min, self.u_max, "u")
        self.x_min = None if x_min is None else as_vector(x_min, "x_min", nx, finite=False)
        self.x_max = None if x_max is None else as_vector(x_max, "x_max", nx, finite=False)
        if self.x_min is not None or self.x_max is not None:
            _check_box(_or(self.x_min, -np.inf, nx), _or(self.x_max, np.inf, nx), "x")
        self.du_max = None if du_max is None else as_vector(du_max, "du_max", nu)
        if self.du_max is not None and np.any(self.du_max <= 0):
            raise ArgumentError(f"du_max must be > 0, got {self.du_max}")
        self.P = self._terminal(terminal)
        self.soft_state = bool(soft_state)
        slack_weight = float(check_scalar(slack_weight, "slack_weight", low=0.0,
                                          low_inclusive=False))
        if time_budget is not None:
            time_budget = float(check_scalar(time_budget, "time_budget", low=0.0,
                                             low_inclusive=False))
        self.time_budget = time_budget
        if fallback is None:
            fallback = LQRController(model, self.Q, self.R, self.u_min, self.u_max)
        elif not callable(getattr(fallback, "control", None)):
            raise TypeError("fallback must have a control(x, x_ref) method, got "
                            f"{type(fallback).__name__}")
        self.fallback = fallback
        self.solver = solver
        self.shortcut = bool(shortcut)
        options = dict(solver_options or {})
        limits = (self.u_min, self.u_max, self.x_min, self.x_max, self.du_max)
        self._cvx = self._qp = self._backend = self._x_ref = None
        if solver in _CVXPY:
            from .mpc_cvxpy import CvxpyMPC  # cvxpy is slow to import; only when asked

            self._cvx = CvxpyMPC(model, self.Q, self.R, self.P, N, *limits, soft=self.soft_state,
                                 slack_weight=slack_weight, solver=_CVXPY[solver],
                                 options=options)
            self.form = "cvxpy"
        else:
            if time_budget is not None:
                options.setdefault("time_limit", time_budget)
            self._backend = solvers.get(solver, **options)
            self._qp = MPCQP(model.A, model.B, self.Q, self.R, self.P, N, *limits,
                             soft=self.soft_state, slack_weight=slack_weight)
            self.form = self._qp.form
        self._set_reference(np.zeros(nx))
        if self._qp is not None:
            vec = self._qp.initial_vectors(np.zeros(nx))
            self._backend.setup(self._qp.H, A=self._qp.A_con, **vec)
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
        """A new episode: forget the previous input, the plan, the counts and the solver's
        warm start, so the episode's inputs do not depend on what the controller did before
        (a resumed study flies the same trials as an uninterrupted one)."""
        self._reset_state()
        if self._backend is not None:
            # back to the state of construction: reference 0 in the QP, the back end rebuilt
            # from the vectors it was set up with (bit-identical answers to a fresh MPC)
            self._x_ref = None
            self._set_reference(np.zeros(self.model.nx))
            self._backend.reset()
        if self._cvx is not None:
            self._cvx.reset()

    def spawn(self):
        """A controller of the same problem with its own memory (warm starts, plan, counts),
        as :meth:`reset` leaves one, or None for the CVXPY forms. Much cheaper than building
        another (the lander's N = 30 MPC takes 13 ms to build): the study flies many trials
        of one paradigm block at once, each with its own."""
        if self._qp is None:
            return None
        other = copy.copy(self)
        other.fallback = copy.copy(self.fallback)
        other._qp = copy.deepcopy(self._qp)  # its vectors change at every step
        other._backend = self._backend.spawn()
        other.reset()
        return other

    def _reset_state(self):
        self._u_prev = None
        self._z = None
        self._plan = None
        self.status, self.used_fallback = "not-run", False
        self.iterations, self.solve_time, self.n_calls = 0, 0.0, 0
        self.fallback_counts = {}
        if hasattr(self.fallback, "reset"):
            self.fallback.reset()

    def control(self, x, x_ref):
        """The first input of the optimal plan from state ``x`` towards ``x_ref``.

        Parameters
        ----------
        x : array_like, (nx,)
        x_ref : array_like, (nx,)

        Returns
        -------
        u : ndarray, (nu,)
            Always finite: the fallback's input when the solve failed (see ``status``).

        Raises
        ------
        DimensionError
            ``x`` or ``x_ref`` has the wrong shape.
        ArgumentError
            ``x`` or ``x_ref`` is not finite.
        """
        t0 = time.perf_counter()
        x = np.asarray(x, dtype=float)
        if x.shape != (self.model.nx,):
            raise DimensionError(f"x must have shape ({self.model.nx},), got {x.shape}")
        self._set_reference(x_ref)
        e0 = x - self._x_ref
        if not np.isfinite(e0).all():
            raise ArgumentError(f"x must be finite, got {x}")
        self.n_calls += 1
        self._plan = None
        if self._cvx is not None:
            status, iterations, u = self._solve_cvxpy(x)
        else:
            status, iterations, u = self._solve_qp(e0)
        elapsed = time.perf_counter() - t0
        if status.ok and self.time_budget is not None and elapsed > self.time_budget:
            status = Status.TIME_LIMIT
        if status.ok and not np.isfinite(u).all():
            status = "non_finite"
        self.status = status.value if isinstance(status, Status) else status
        self.iterations = iterations
        self.used_fallback = not (isinstance(status, Status) and status.ok)
        if self.used_fallback:
            u = self._fallback(x)
        self._u_prev = u
        self.solve_time = time.perf_counter() - t0
        return u

    # ---- internals ---------------------------------------------------------------------
    def _set_reference(self, x_ref):
        """Recompute what depends on the reference, when it changed."""
        if self._x_ref is not None and np.array_equal(self._x_ref, x_ref):
            return
        m = self.model
        self._x_ref = as_array(x_ref, "x_ref", shape=(m.nx,)).copy()
        self._u_ss = m.steady_input(self._x_ref)
        self._z = None
        if self._qp is not None:
            d = m.A @ self._x_ref + m.B @ self._u_ss + m.c - self._x_ref
            self._qp.set_reference(self._x_ref, self._u_ss, d)
            if self._backend.n is not None:
                self._backend.update(**self._qp.initial_vectors(np.zeros(m.nx)))

    def _solve_qp(self, e0):
        qp = self._qp
        vectors = qp.step_vectors(e0, *self._first_rate(self._u_ss))
        if self.shortcut:
            v, ok = qp.unconstrained(e0)
            if ok:
                self._z, self._e0 = v, e0
                return Status.SOLVED, 0, self._u_ss + v[: qp.nu]
        self._backend.update(**vectors)
        # (a shortcut solution holds the inputs only; the sparse form then starts cold)
        if (self._z is not None and len(self._z) == qp.n
                and self._backend.takes_primal_warm_start):
            self._backend.warm_start(x=qp.shifted(self._z))
        try:
            res = self._backend.solve()
        except solvers.SolverError:
            return Status.ERROR, 0, None
        if not res.status.ok:
            self._z = None
            return res.status, res.iterations, None
        self._z, self._e0 = res.x, e0
        off = qp.N * qp.nx if qp.form == "sparse" else 0
        return res.status, res.iterations, self._u_ss + res.x[off:off + qp.nu]

    def _first_rate(self, offset):
        """(previous input - offset, its rate bound) for the first step of a rate limit.

        Without a previous input the bound is the width of the input box (1e6 where open)
        around the steady input clipped to the box: v_0 is then free inside the box, and the
        numbers stay in the solvers' comfortable range.
        """
        if self.du_max is None:
            return None, None
        if self._u_prev is not None:
            return self._u_prev - offset, self.du_max
        span = np.where(np.isfinite(self.u_max - self.u_min), self.u_max - self.u_min, 1e6)
        return np.clip(self._u_ss, self.u_min, self.u_max) - offset, span

    def _solve_cvxpy(self, x):
        status, iterations = self._cvx.solve(x, self._x_ref, self._u_ss,
                                             *self._first_rate(0.0))
        if not status.ok:
            return status, iterations, None
        self._plan = self._cvx.plan()
        return status, iterations, self._plan[0][0].copy()

    def _fallback(self, x):
        self._z, self._plan = None, None
        u = np.asarray(self.fallback.control(x, self._x_ref), dtype=float)
        self.fallback_counts[self.status] = self.fallback_counts.get(self.status, 0) + 1
        if u.shape != (self.model.nu,) or not np.isfinite(u).all():
            u = np.clip(self._u_ss, self.u_min, self.u_max)  # last resort, never NaN
        return u

    def _planned(self):
        if self._plan is None and self._z is not None:
            v, e, s = self._qp.split(self._z, self._e0)
            self._plan = (self._u_ss + v, self._x_ref + e, s)
        return self._plan

    @property
    def u_plan(self):
        """Planned inputs (N, nu) of the last call, or None after a fallback."""
        p = self._planned()
        return None if p is None else p[0]

    @property
    def x_plan(self):
        """Predicted states (N+1, nx) of the last call, or None after a fallback."""
        p = self._planned()
        return None if p is None else p[1]

    @property
    def slack(self):
        """Slacks (N, nb) of the soft state bounds in the last plan (empty without them)."""
        p = self._planned()
        return np.zeros((self.N, 0)) if p is None else p[2]

    @property
    def max_slack(self):
        """Largest slack of the last plan (0.0 without soft state bounds)."""
        s = self.slack
        return float(s.max()) if s.size else 0.0


def _or(v, fill, n):
    return np.full(n, fill) if v is None else v


def _check_box(lo, hi, name):
    if np.any(lo > hi):
        raise ArgumentError(f"{name}_min must be <= {name}_max, got {lo} and {hi}")
