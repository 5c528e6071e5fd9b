"""Minimal-intervention gates: apply the safe input closest to the user's.

A *state gate* needs more than the two inputs: the system's state, a model of it and the
task's safe set. It is built from its spec like any gate (``gating.get("safety-filter:
horizon=20")``), then bound with :meth:`StateGate.bind` to a model (``A``, ``B``, ``c``), a
safe set ``H x <= h`` and the input box; :class:`~mpc_koopman.SharedController` binds it to
its controller's model and box and the ``safe_set`` it is given, and passes the states of
its systems to :meth:`StateGate.apply`. A bound gate equals only itself (two bindings to
different models must not share an arbitration).

"Safe" means: holding the input for the gate's horizon keeps the model's predicted states
in the safe set. A user input that is safe, and inside the box, passes unchanged, exactly;
otherwise

* ``safety-filter``: the first input of the plan u_0..u_{N-1} that minimises
  ``|u_0 - u_user|^2 + weight * sum_k |u_k - u_user|^2`` with the predicted states in the safe
  set, through the exact penalty ``penalty * sum(s)`` on slacks ``s >= 0``, one per row of
  the safe set, its worst violation over the horizon (so the QP is never infeasible), and
  the inputs in the box; one condensed QP per system on a back end of :mod:`solvers`.
* ``sampled-filter``: the authors' baseline (Broad et al., RSS 2019): ``n`` constant inputs
  drawn uniformly in the box, each held over the horizon on the model; the safe one closest
  to the user's input, or, if none is safe, the one whose worst violation is smallest.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

import solvers
from mpc_koopman.control.mpc.condensed import prediction_matrices
from mpc_koopman.control.mpc.engine import (
    STATE_LIMIT,
    check_time_budget,
    install,
    make_backend,
    over_budget,
)
from mpc_koopman.control.mpc.formulation import check_horizon
from mpc_koopman.core.errors import ArgumentError, DimensionError
from mpc_koopman.core.validation import as_array, check_scalar
from mpc_koopman.shared.gates import Gate, register
from solvers import Status

__all__ = ["StateGate", "SafetyFilter", "SampledFilter", "check_safe_set", "hold_violation",
           "MAX_GATE_HORIZON", "MAX_FILTER_ENTRIES", "MAX_SAMPLED_HOLDS", "MAX_SAMPLED_WORK"]

#: Largest horizon of a state gate. A filtered input's work grows with it (the QP filter's
#: bind and solve about as its cube, the sampled filter's linearly); the gates look ahead
#: tens of steps, and this keeps one step of a game loop bounded.
MAX_GATE_HORIZON = 200
#: Largest dense size, in entries, of the QP filter's matrices (the prediction matrix
#: ``N nx x N nu`` plus the constraint matrix ``N m x (N nu + m)``, m rows of the safe set),
#: checked at binding: it bounds the filter's memory and the work of each solve.
MAX_FILTER_ENTRIES = 4_000_000
#: Largest ``n * horizon`` of the sampled filter (model steps per filtered input), checked
#: at construction: its memory and work per filtered input are proportional to it.
MAX_SAMPLED_HOLDS = 1_000_000
#: Largest ``n * horizon * nx * (nx + m)`` of the sampled filter (multiply-adds per
#: filtered input with nx states and m rows of the safe set), checked at binding.
MAX_SAMPLED_WORK = 100_000_000


def _check_work(work: int, limit: int, name: str, what: str) -> None:
    """ArgumentError naming the limit if ``work`` (``what``, spelled out) exceeds it."""
    if work > limit:
        raise ArgumentError(f"{what} = {work}, more than {name} = {limit}: a filtered input's "
                            "work is bounded; use a shorter horizon or fewer samples")


def check_safe_set(safe_set: Any, nx: int) -> tuple[np.ndarray, np.ndarray]:
    """``(H (m, nx), h (m,))`` as float arrays, finite; raises ArgumentError or DimensionError."""
    try:
        H, h = safe_set
    except (TypeError, ValueError):
        raise ArgumentError(f"safe_set must be a pair (H, h) with H x <= h, got {safe_set!r}") \
            from None
    H = as_array(H, "safe_set H", shape=(None, nx))
    h = as_array(h, "safe_set h", shape=(len(H),))
    return H, h


def hold_violation(A: np.ndarray, B: np.ndarray, c: np.ndarray, H: np.ndarray, h: np.ndarray,
                   X0: np.ndarray, U: np.ndarray, N: int) -> np.ndarray:
    """The worst violation ``max_k max(H x_k - h)`` (k = 1..N) of each system i holding
    ``U[i]`` from ``X0[i]`` on x+ = A x + B u + c: (k,); <= 0 is safe. X0 (k, nx), U (k, nu)."""
    X, drive = X0, U @ B.T + c
    worst = np.full(len(X0), -np.inf)
    for _ in range(N):
        X = X @ A.T + drive
        worst = np.maximum(worst, (X @ H.T - h).max(axis=1))
    return worst


class StateGate(Gate):
    """Base of the gates that need the state, a model and a safe set (see the module
    docstring): a subclass defines :meth:`filter` on bound data; :meth:`bind` binds."""

    needs_state = True

    def __init__(self, horizon: int = 20, dead_low: Any = None, dead_high: Any = None,
                 nu: int | None = None) -> None:
        super().__init__(dead_low, dead_high, nu)
        self.horizon = check_horizon(horizon)
        if self.horizon > MAX_GATE_HORIZON:
            raise ArgumentError(f"`horizon == {self.horizon}`, must be <= MAX_GATE_HORIZON = "
                                f"{MAX_GATE_HORIZON} (the {self.name} gate's work per filtered "
                                "input grows with it)")
        self._bound: Any = None  # the bound data (a dict of arrays), None unbound

    def bind(self, model: Any, safe_set: Any, u_min: Any, u_max: Any) -> StateGate:
        """A copy of this gate bound to ``model`` (``A``, ``B``, ``c``), the safe set
        ``(H, h)`` and the input box (nu,) each; raises DimensionError for shapes that do
        not fit, ArgumentError for a non-finite or inverted box or a binding whose work per
        filtered input is above the gate's bound."""
        A, B = np.asarray(model.A, dtype=float), np.asarray(model.B, dtype=float)
        c = np.asarray(getattr(model, "c", np.zeros(len(A))), dtype=float)
        nx, nu = B.shape
        H, h = check_safe_set(safe_set, nx)
        lo, hi = as_array(u_min, "u_min", shape=(nu,)), as_array(u_max, "u_max", shape=(nu,))
        if np.any(lo > hi):
            raise ArgumentError(f"u_min must be <= u_max, got {lo} and {hi}")
        self.check_nu(nu)
        self._check_bound_work(nx, nu, len(H))
        bound = type(self)(**self.params())
        bound._bound = {"A": A, "B": B, "c": c, "H": H, "h": h, "lo": lo, "hi": hi}
        bound._prepare()
        return bound

    @property
    def bound(self) -> bool:
        return self._bound is not None

    def _check_bound_work(self, nx: int, nu: int, m: int) -> None:
        """Refuse (ArgumentError naming the limit) a binding to ``nx`` states, ``nu`` inputs
        and ``m`` rows of the safe set whose work per filtered input is above the gate's
        bound, before anything is built (a subclass may)."""

    def _prepare(self) -> None:
        """Work out what every call on the bound data reuses (a subclass may)."""

    def _key(self):  # a bound gate is equal only to itself
        return super()._key() + ((None,) if self._bound is None else (id(self),),)

    def rule(self, u_user: np.ndarray, u_opt: np.ndarray, agree: Any) -> np.ndarray:
        raise ArgumentError(f"the {self.name} gate needs the states: it is applied through "
                            "apply(u_user, u_opt, X) once bound (see mpc_koopman.shared.safety)")

    def __call__(self, u_user: np.ndarray, u_opt: np.ndarray) -> np.ndarray:
        return self.rule(u_user, u_opt, None)

    agreement = __call__

    def explain(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray,
                u_applied: np.ndarray) -> np.ndarray:
        """Per input (k, nu): ``"passed"`` where the applied value is the user's (a safe
        input passes exactly), else ``"filtered"`` (the filter's safe input)."""
        return np.where(u_applied == u_user, "passed", "filtered")

    def decide(self, u_user: np.ndarray, u_opt: np.ndarray,
               X: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(u_applied, decision)`` (k, nu) each for the states ``X`` (k, nx): :meth:`apply`
        and :meth:`explain`."""
        u, agree = self.apply(u_user, u_opt, X)
        return u, self.explain(u_user, u_opt, agree, u)

    def apply(self, u_user: np.ndarray, u_opt: np.ndarray, X: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        """``(u_applied, agree)`` (k, nu) each for the states ``X`` (k, nx)."""
        if self._bound is None:
            raise ArgumentError(f"the {self.name} gate is not bound to a model and a safe set "
                                "(StateGate.bind, or SharedController(..., safe_set=...))")
        if X is None or np.shape(X) != (len(u_user), len(self._bound["A"])):
            raise DimensionError(f"the {self.name} gate needs the states X (k, nx), got "
                                 f"{None if X is None else np.shape(X)}")
        signs = np.sign if self.dead_zone is None else self.dead_zone.signs
        agree = signs(u_user) == signs(u_opt)
        b = self._bound
        inside = ((u_user >= b["lo"]) & (u_user <= b["hi"])).all(axis=1)
        safe = inside & (hold_violation(b["A"], b["B"], b["c"], b["H"], b["h"], X, u_user,
                                        self.horizon) <= 0.0)
        out = u_user.copy()
        for i in np.flatnonzero(~safe).tolist():
            out[i] = self.filter(X[i], u_user[i])
        return out, agree

    def filter(self, x: np.ndarray, u_user: np.ndarray) -> np.ndarray:
        """The input (nu,) for one system at state ``x`` whose user input is not safe."""
        raise NotImplementedError


@register("safety-filter")
class SafetyFilter(StateGate):
    """The QP safety filter (module docstring), on the MPC engine's pieces: the prediction
    matrices of the condensed form, one back end from
    :func:`~mpc_koopman.control.mpc.engine.make_backend` set up at binding and updated per
    filtered input, the time budget, and the fallback of a failed solve (the user's input
    clipped to the box).

    Parameters
    ----------
    horizon : int
        Steps N of the plan, in [1, :data:`MAX_GATE_HORIZON`]; at binding the QP's matrices
        must hold at most :data:`MAX_FILTER_ENTRIES` entries.
    weight : float
        Weight (>= 0) of the plan's later inputs' distance to the user's.
    penalty : float
        Exact-penalty weight (> 0) of the state rows' slacks.
    solver : str
        A back end of :func:`solvers.available`.
    time_budget : float, optional
        Seconds per filtered input, finite, > 0: the back end's time limit, and an answer
        that still takes longer is discarded (status ``TIME_LIMIT``, the fallback).
    dead_low, dead_high, nu :
        As for :class:`~mpc_koopman.shared.gates.Gate` (the agreement's signs).

    Attributes
    ----------
    status : solvers.Status or None
        Of the last filtered input (None before one): ``SOLVED`` or ``SOLVED_INACCURATE``,
        or why the fallback acted (``STATE_LIMIT``: a state entry beyond
        :data:`~mpc_koopman.control.mpc.STATE_LIMIT`, ``NON_FINITE``, the solver's status).
    last_plan : ndarray (N, nu) or None
        The plan of the last filtered input (None after a fallback).

    Raises
    ------
    UnknownSolverError
        ``solver`` is not installed (``solvers.SolverNotFound``).
    """

    def __init__(self, horizon: int = 20, weight: float = 1e-3, penalty: float = 1e3,
                 solver: str = "daqp", time_budget: float | None = None,
                 dead_low: Any = None, dead_high: Any = None, nu: int | None = None) -> None:
        super().__init__(horizon, dead_low, dead_high, nu)
        self.weight = float(check_scalar(weight, "weight", low=0.0))
        self.penalty = float(check_scalar(penalty, "penalty", low=0.0, low_inclusive=False))
        self.time_budget = check_time_budget(time_budget)
        make_backend(solver)  # (a solver not installed refused with the spec, before binding)
        self.solver = solver
        self.status: Status | None = None

    def _check_bound_work(self, nx: int, nu: int, m: int) -> None:
        N = self.horizon
        _check_work(N * nx * N * nu + N * m * (N * nu + m), MAX_FILTER_ENTRIES,
                    "MAX_FILTER_ENTRIES", f"the QP filter's matrix entries at horizon {N}, "
                    f"nx = {nx}, nu = {nu}, {m} rows of the safe set")

    def _prepare(self):
        b, N = self._bound, self.horizon
        nx, nu = b["B"].shape
        Sx, Su, Sd = prediction_matrices(b["A"], b["B"], N)
        m = len(b["H"])
        HH = np.kron(np.eye(N), b["H"])  # (N m, N nx)
        self._G, self._Hx, self._Hd = HH @ Su, HH @ Sx, HH @ (Sd @ b["c"])
        self._h = np.tile(b["h"], N)
        w = np.full(N, self.weight)
        w[0] = 1.0
        self._w = np.repeat(w, nu)  # per entry of U
        # one slack per row of the safe set, its worst violation over the horizon: the same
        # exact penalty as a slack per step, with a QP of N nu + m variables
        n_u, n_s = N * nu, m
        P = np.zeros((n_u + n_s, n_u + n_s))
        P[:n_u, :n_u] = np.diag(2.0 * self._w)
        P[n_u:, n_u:] = 2e-6 * np.eye(n_s)  # (a tiny quadratic keeps the Hessian definite)
        A = np.hstack([self._G, -np.tile(np.eye(m), (N, 1))])
        self._n_u, self._n_s = n_u, n_s
        self._lo, self._hi = np.tile(b["lo"], N), np.tile(b["hi"], N)
        lb = np.concatenate([self._lo, np.zeros(n_s)])
        ub = np.concatenate([self._hi, np.full(n_s, solvers.INF)])
        self._backend = make_backend(self.solver, time_budget=self.time_budget)
        install(self._backend, P, dict(q=np.zeros(n_u + n_s), l=np.full(N * m, -solvers.INF),
                                       u=self._h.copy(), lb=lb, ub=ub), A=A)
        self.last_plan, self.status = None, None

    def filter(self, x: np.ndarray, u_user: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        b = self._bound
        target = np.tile(u_user, self.horizon)
        q = np.concatenate([-2.0 * self._w * target, np.full(self._n_s, self.penalty)])
        U = None
        if not np.all(np.abs(x) <= STATE_LIMIT):  # (False for NaN too)
            status = Status.STATE_LIMIT
        else:
            upper = self._h - self._Hx @ x - self._Hd
            if not (np.isfinite(q).all() and np.isfinite(upper).all()):
                status = Status.NON_FINITE
            else:
                install(self._backend, None, dict(q=q, u=upper))
                res = self._backend.solve()
                status = res.status
                if status.ok:
                    U = np.clip(res.x[: self._n_u], self._lo, self._hi)
                    if over_budget(t0, self.time_budget):
                        status, U = Status.TIME_LIMIT, None
        self.status = status
        if U is None:  # the fallback (never seen but for a state beyond the limit or a
            self.last_plan = None  # budget: the QP is always feasible)
            return np.clip(u_user, b["lo"], b["hi"])
        self.last_plan = U.reshape(self.horizon, -1)  # the plan of the last filtered input
        return U[: len(u_user)].copy()


@register("sampled-filter")
class SampledFilter(StateGate):
    """The sampling filter of the authors' follow-up (module docstring).

    Parameters
    ----------
    n : int
        Constant inputs sampled (>= 1), with ``n * horizon`` at most
        :data:`MAX_SAMPLED_HOLDS` and, at binding, ``n * horizon * nx * (nx + m)`` at most
        :data:`MAX_SAMPLED_WORK` (m rows of the safe set): the work per filtered input.
    horizon : int
        Steps each is held, in [1, :data:`MAX_GATE_HORIZON`].
    seed : int
        Seed of the samples (drawn once, at binding).
    dead_low, dead_high, nu :
        As for :class:`~mpc_koopman.shared.gates.Gate`.
    """

    def __init__(self, n: int = 10000, horizon: int = 30, seed: int = 0, dead_low: Any = None,
                 dead_high: Any = None, nu: int | None = None) -> None:
        super().__init__(horizon, dead_low, dead_high, nu)
        self.n = int(check_scalar(n, "n", low=1, integer=True))
        self.seed = int(check_scalar(seed, "seed", low=0, integer=True))
        _check_work(self.n * self.horizon, MAX_SAMPLED_HOLDS, "MAX_SAMPLED_HOLDS",
                    f"n * horizon = {self.n} * {self.horizon}")

    def _check_bound_work(self, nx: int, nu: int, m: int) -> None:
        _check_work(self.n * self.horizon * nx * (nx + m), MAX_SAMPLED_WORK, "MAX_SAMPLED_WORK",
                    f"n * horizon * nx * (nx + m) = {self.n} * {self.horizon} * {nx} * "
                    f"({nx} + {m})")

    def _prepare(self):
        b = self._bound
        rng = np.random.default_rng(self.seed)
        self._samples = b["lo"] + (b["hi"] - b["lo"]) * rng.random((self.n, len(b["lo"])))

    def filter(self, x: np.ndarray, u_user: np.ndarray) -> np.ndarray:
        b = self._bound
        X0 = np.broadcast_to(x, (self.n, len(x)))
        worst = hold_violation(b["A"], b["B"], b["c"], b["H"], b["h"], X0, self._samples,
                               self.horizon)
        safe = worst <= 0.0
        if safe.any():
            distance = np.where(safe, ((self._samples - u_user) ** 2).sum(axis=1), np.inf)
            return self._samples[int(np.argmin(distance))].copy()
        return self._samples[int(np.argmin(worst))].copy()
