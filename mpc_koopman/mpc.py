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

Limits and failures
-------------------
* Size: a problem whose QP would need more than :data:`MAX_QP_BYTES` (estimated from the
  sizes by :func:`~mpc_koopman.qp_build.qp_bytes`) is refused before anything is built;
  :func:`check_size` is that check, for a caller that wants it before other work.
* States: a state with an entry beyond :data:`STATE_LIMIT` in magnitude is not handed to a
  QP solver (its costs, ~x**2, exceed what double precision resolves); ``control`` returns
  the fallback's input with status ``"state_limit"``. A NaN or infinite state is refused
  (``ArgumentError``), as is a reference beyond the limit.
* Time: every back end stops by itself (a default iteration cap in each), and
  ``time_budget`` is handed to it as its time limit (the solver's own, or an iteration cap
  sized from it); an answer that took longer is still discarded.
* Answers: a first input outside the box by more than :data:`BOX_TOL` (relative to
  max(1, |bound|)) becomes the fallback's input with status ``"error"``, a non-finite one
  with ``"non_finite"``; one inside that tolerance is clipped onto the box. What
  ``control`` returns is always finite and inside [u_min, u_max].
"""

import copy
import time

import numpy as np

import solvers
from solvers import Status

from .errors import ArgumentError, DimensionError
from .linear_model import LinearModel
from .lqr import LQRController, lqr
from .qp_build import MPCQP, qp_bytes
from .validation import as_array, as_vector, check_box, check_scalar, check_symmetric_psd

__all__ = ["MPC", "check_size", "STATE_LIMIT", "MAX_QP_BYTES", "BOX_TOL"]

_CVXPY = {"cvxpy-osqp": "OSQP", "cvxpy-clarabel": "CLARABEL"}

#: Largest magnitude of a state entry (and of a reference entry) that ``MPC.control`` hands
#: to a QP solver, in the model's units. Beyond it: the fallback, status ``"state_limit"``.
STATE_LIMIT = 1e8
#: Largest memory, in bytes, the QP of one MPC may need (1 GiB; see :func:`check_size`).
MAX_QP_BYTES = 2**30
#: How far a solver's first input may leave the input box, relative to max(1, |bound|), and
#: still be taken (clipped onto the box); ADMM solvers at their default tolerance stay well
#: within it, a wrong answer does not.
BOX_TOL = 1e-3


def check_size(nx, nu, horizon, *, n_bounded=0, rate_limit=False, soft=True, dense=True):
    """Refuse an MPC problem whose QP would need more than :data:`MAX_QP_BYTES`.

    The MPC calls this before it builds anything; a program that builds an MPC late (a
    study, after flying other stages) can call it first.

    Parameters
    ----------
    nx, nu : int
        States and inputs, >= 1.
    horizon : int
        N >= 1.
    n_bounded : int
        Number of states with a finite bound (0: no state bounds, the condensed form).
    rate_limit : bool
        ``du_max`` given.
    soft : bool
        Soft state bounds (slack variables).
    dense : bool
        The back end holds the QP dense (DAQP, ProxQP, dense qpsolvers solvers: the
        default, the larger estimate); ``solvers.get(name).holds_dense`` tells.

    Returns
    -------
    int
        The estimate, bytes (:func:`~mpc_koopman.qp_build.qp_bytes`).

    Raises
    ------
    ArgumentError
        A size that is not an integer >= 1 (``n_bounded``: in [0, nx]), or an estimate
        above the limit; the message gives the estimate, the limit and the largest horizon
        that fits.

    Examples
    --------
    >>> check_size(6, 2, 30)
    771840
    >>> check_size(6, 2, 100_000)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    mpc_koopman.errors.ArgumentError: horizon 100000 with nx = 6, nu = 2 needs about ...
    """
    for value, name in ((nx, "nx"), (nu, "nu"), (horizon, "horizon")):
        check_scalar(value, name, low=1, integer=True)
    check_scalar(n_bounded, "n_bounded", low=0, high=nx, integer=True)
    form = (n_bounded, bool(rate_limit), bool(soft), bool(dense))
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
        f"(mpc_koopman.mpc.MAX_QP_BYTES); {fits}"
    )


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
        N >= 1 steps; with the sizes, within :func:`check_size`'s limit.
    u_min, u_max : array_like, (nu,) or float
        Input box (always on): ``-inf`` in ``u_min`` / ``inf`` in ``u_max`` for an open
        side; NaN (and ``inf`` in ``u_min``, ``-inf`` in ``u_max``) refused.
    x_min, x_max : array_like, (nx,) or float, optional
        State box on x_1..x_N; ``-inf``/``inf`` entries leave a state free, as above.
    du_max : array_like, (nu,) or float, optional
        Rate limit per step, finite, > 0. The first step is measured against the input
        returned by the previous call (not limited on the first call after construction or
        ``reset``).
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
        Seconds per call, finite, > 0: the back end's time limit (unless ``solver_options``
        gives ``time_limit``), and a solve that still takes longer is discarded (status
        ``"time_limit"``).
    fallback : controller, optional
        Object with ``control(x, x_ref)``; default the clipped LQR of the same weights. Its
        input is clipped to the box; a non-finite one (or an ``ArithmeticError``) is replaced
        by the steady input clipped to the box.
    shortcut : bool
        Return the unconstrained optimum without calling the back end when it is feasible.
    solver_options : dict, optional
        ``tol``, ``max_iter``, ``time_limit`` or the solver's own settings, checked against
        what the solver knows (see :class:`solvers.base.QPBackend`).

    Attributes
    ----------
    status : str
        Last call: ``"solved"``/``"solved_inaccurate"``, or why the fallback acted:
        ``"infeasible"``, ``"unbounded"``, ``"max_iter"``, ``"time_limit"``, ``"error"``
        (also: an answer outside the box), ``"non_finite"``, ``"state_limit"`` (a state
        entry beyond :data:`STATE_LIMIT`; no solver called).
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
        ``model`` is not a LinearModel, ``fallback`` has no ``control``, ``solver`` is not a
        string or ``solver_options`` not a dict.
    DimensionError
        A weight or a bound has the wrong shape.
    ArgumentError
        A weight is not symmetric (semi)definite, ``horizon`` < 1, a bound NaN or crossed,
        ``du_max`` <= 0, ``terminal`` is not understood, a setting of ``solver_options``
        unknown to the solver or out of its domain, the problem too large
        (:func:`check_size`).
    solvers.SolverNotFound
        ``solver`` is not installed (the message lists those that are).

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
        # every argument is checked, and the size too, before anything is built
        if not isinstance(model, LinearModel):
            raise TypeError(f"model must be a LinearModel, got {type(model).__name__}")
        nx, nu = model.nx, model.nu
        self.model = model
        self.N = N = check_scalar(horizon, "horizon", low=1, integer=True)
        self.u_min, self.u_max = check_box(u_min, u_max, "u", nu)
        self.x_min = self.x_max = None
        n_bounded = 0
        if x_min is not None or x_max is not None:
            lo, hi = check_box(-np.inf if x_min is None else x_min,
                               np.inf if x_max is None else x_max, "x", nx)
            self.x_min = None if x_min is None else lo
            self.x_max = None if x_max is None else hi
            n_bounded = int(np.count_nonzero(np.isfinite(lo) | np.isfinite(hi)))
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
        backend = self._backend_for(solver, solver_options, time_budget)
        check_size(nx, nu, N, n_bounded=n_bounded, rate_limit=self.du_max is not None,
                   soft=self.soft_state, dense=backend.holds_dense)
        self.Q = check_symmetric_psd(as_array(Q, "Q", shape=(nx, nx)), "Q")
        self.R = check_symmetric_psd(as_array(R, "R", shape=(nu, nu)), "R", definite=True)
        self.P = self._terminal(terminal)
        if fallback is None:
            fallback = LQRController(model, self.Q, self.R, self.u_min, self.u_max)
        self.fallback = fallback
        self.solver = solver
        self.shortcut = bool(shortcut)
        # answers within BOX_TOL of the box are taken (and clipped), as lists for speed
        slack = BOX_TOL * np.maximum(1.0, np.abs(np.concatenate([self.u_min, self.u_max])))
        self._lo_tol = (self.u_min - slack[:nu]).tolist()
        self._hi_tol = (self.u_max + slack[nu:]).tolist()
        limits = (self.u_min, self.u_max, self.x_min, self.x_max, self.du_max)
        self._cvx = self._qp = self._backend = self._x_ref = None
        if solver in _CVXPY:
            from .mpc_cvxpy import CvxpyMPC  # cvxpy is slow to import; only when asked

            self._cvx = CvxpyMPC(model, self.Q, self.R, self.P, N, *limits, soft=self.soft_state,
                                 slack_weight=slack_weight, solver=_CVXPY[solver],
                                 options=backend.options)
            self.form = "cvxpy"
        else:
            self._backend = backend
            self._qp = MPCQP(model.A, model.B, self.Q, self.R, self.P, N, *limits,
                             soft=self.soft_state, slack_weight=slack_weight)
            self.form = self._qp.form
        self._set_reference(np.zeros(nx))
        if self._qp is not None:
            vec = self._qp.initial_vectors(np.zeros(nx))
            self._backend.setup(self._qp.H, A=self._qp.A_con, **vec)
        self._reset_state()

    @staticmethod
    def _backend_for(solver, solver_options, time_budget):
        """The back end ``solver`` with its settings checked (for the cvxpy forms it only
        checks and translates them: its ``options`` go to the cvxpy formulation)."""
        if solver_options is None:
            options = {}
        elif isinstance(solver_options, dict):
            options = dict(solver_options)
        else:
            raise TypeError(f"solver_options must be a dict, got {type(solver_options).__name__}")
        for key in options:
            if not isinstance(key, str):
                raise ArgumentError(f"solver_options keys must be setting names (str), got "
                                    f"{key!r:.40}")
        if time_budget is not None:
            options.setdefault("time_limit", time_budget)
        try:
            return solvers.get(solver, **options)
        except solvers.SettingError as exc:
            raise ArgumentError(f"solver_options: {exc}") from exc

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
            Finite; an entry beyond :data:`STATE_LIMIT` in magnitude gets the fallback's
            input (status ``"state_limit"``).
        x_ref : array_like, (nx,)
            Finite, entries within :data:`STATE_LIMIT`.

        Returns
        -------
        u : ndarray, (nu,)
            Always finite and inside [u_min, u_max]: the fallback's input when the solve
            failed or was not tried (see ``status``).

        Raises
        ------
        DimensionError
            ``x`` or ``x_ref`` has the wrong shape.
        ArgumentError
            ``x`` or ``x_ref`` is not numeric or not finite, or ``x_ref`` is beyond the
            limit.
        """
        t0 = time.perf_counter()
        try:
            x = np.asarray(x, dtype=float)
        except OverflowError as exc:  # a Python int beyond the floats
            raise ArgumentError("x must be finite, found a value beyond the float range") from exc
        except (TypeError, ValueError) as exc:
            raise ArgumentError(f"x must be a numeric array, got {type(x).__name__}") from exc
        if x.shape != (self.model.nx,):
            raise DimensionError(f"x must have shape ({self.model.nx},), got {x.shape}")
        self._set_reference(x_ref)
        in_range = all(-STATE_LIMIT <= v <= STATE_LIMIT for v in x.tolist())  # False for NaN
        if not in_range and not np.isfinite(x).all():
            raise ArgumentError(f"x must be finite, got {x}")
        self.n_calls += 1
        self._plan = None
        if not in_range:
            status, iterations, u = "state_limit", 0, None
        elif self._cvx is not None:
            status, iterations, u = self._solve_cvxpy(x)
        else:
            status, iterations, u = self._solve_qp(x - self._x_ref)
        if u is not None:
            status, u = self._in_box(status, u)
        elapsed = time.perf_counter() - t0
        if u is not None and self.time_budget is not None and elapsed > self.time_budget:
            status = Status.TIME_LIMIT
        self.status = status.value if isinstance(status, Status) else status
        self.iterations = iterations
        self.used_fallback = status not in (Status.SOLVED, Status.SOLVED_INACCURATE)
        if self.used_fallback:
            u = self._fallback(x)
        self._u_prev = u
        self.solve_time = time.perf_counter() - t0
        return u

    # ---- internals ---------------------------------------------------------------------
    def _in_box(self, status, u):
        """(status, u clipped onto the box) for a solver's first input ``u`` (nu,) within
        :data:`BOX_TOL` of the box; ("non_finite" or error, None) otherwise."""
        if all(lo <= v <= hi for v, lo, hi in zip(u.tolist(), self._lo_tol, self._hi_tol)):
            return status, np.minimum(np.maximum(u, self.u_min, out=u), self.u_max, out=u)
        return ("non_finite" if not np.isfinite(u).all() else Status.ERROR), None

    def _set_reference(self, x_ref):
        """Recompute what depends on the reference, when it changed."""
        if self._x_ref is not None and np.array_equal(self._x_ref, x_ref):
            return
        m = self.model
        x_ref = as_array(x_ref, "x_ref", shape=(m.nx,))
        if np.abs(x_ref).max() > STATE_LIMIT:
            raise ArgumentError(f"x_ref must have entries within +-{STATE_LIMIT:g} "
                                f"(mpc_koopman.mpc.STATE_LIMIT), got {x_ref}")
        self._x_ref = x_ref.copy()
        self._u_ss = m.steady_input(self._x_ref)
        self._z = None
        if self._qp is not None:
            d = m.A @ self._x_ref + m.B @ self._u_ss + m.c - self._x_ref
            self._qp.set_reference(self._x_ref, self._u_ss, d)
            if self._backend.n is not None:
                self._backend.update(**self._qp.initial_vectors(np.zeros(m.nx)))

    def _solve_qp(self, e0):
        """(status, iterations, first input or None) of the QP at ``e0`` = x - x_ref."""
        qp = self._qp
        vectors = qp.step_vectors(e0, *self._first_rate(self._u_ss))
        if self.shortcut:
            v, ok = qp.unconstrained(e0)
            if ok:
                self._z, self._e0 = v, e0
                return Status.SOLVED, 0, self._u_ss + v[: qp.nu]
        try:  # (a SolverError: vectors that overflowed, a back end that crashed)
            self._backend.update(**vectors)
            # (a shortcut solution holds the inputs only; the sparse form then starts cold)
            if (self._z is not None and len(self._z) == qp.n
                    and self._backend.takes_primal_warm_start):
                self._backend.warm_start(x=qp.shifted(self._z))
            res = self._backend.solve()
        except solvers.SolverError:
            self._z = None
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
        """The fallback's input at ``x``, inside the box; the steady input clipped to the box
        when the fallback gives no finite (nu,) input."""
        self._z, self._plan = None, None
        self.fallback_counts[self.status] = self.fallback_counts.get(self.status, 0) + 1
        try:
            u = np.asarray(self.fallback.control(x, self._x_ref), dtype=float)
        except ArithmeticError:  # e.g. the LQR's input infinite on an open side of the box
            u = None
        if u is None or u.shape != (self.model.nu,) or not np.isfinite(u).all():
            u = self._u_ss  # last resort, never NaN
        return np.clip(u, self.u_min, self.u_max)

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

