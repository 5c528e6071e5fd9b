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

import numpy as np

import solvers
from mpc_koopman.control.mpc.condensed import prediction_matrices
from mpc_koopman.core.errors import ArgumentError, DimensionError
from mpc_koopman.core.validation import as_array, check_scalar
from mpc_koopman.shared.gates import REGISTRY, Gate

__all__ = ["StateGate", "SafetyFilter", "SampledFilter", "check_safe_set", "hold_violation"]


def check_safe_set(safe_set, nx):
    """``(H (m, nx), h (m,))`` as float arrays, finite; raises ArgumentError or DimensionError."""
    try:
        H, h = safe_set
    except (TypeError, ValueError):
        raise ArgumentError(f"safe_set must be a pair (H, h) with H x <= h, got {safe_set!r}") \
            from None
    H = as_array(H, "safe_set H", shape=(None, nx))
    h = as_array(h, "safe_set h", shape=(len(H),))
    return H, h


def hold_violation(A, B, c, H, h, X0, U, N):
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

    def __init__(self, horizon=20, dead_low=None, dead_high=None, nu=None):
        super().__init__(dead_low, dead_high, nu)
        self.horizon = int(check_scalar(horizon, "horizon", low=1, high=1000, integer=True))
        self._bound = None

    def bind(self, model, safe_set, u_min, u_max):
        """A copy of this gate bound to ``model`` (``A``, ``B``, ``c``), the safe set
        ``(H, h)`` and the input box (nu,) each; raises DimensionError for shapes that do
        not fit, ArgumentError for a non-finite or inverted box."""
        A, B = np.asarray(model.A, dtype=float), np.asarray(model.B, dtype=float)
        c = np.asarray(getattr(model, "c", np.zeros(len(A))), dtype=float)
        nx, nu = B.shape
        H, h = check_safe_set(safe_set, nx)
        lo, hi = as_array(u_min, "u_min", shape=(nu,)), as_array(u_max, "u_max", shape=(nu,))
        if np.any(lo > hi):
            raise ArgumentError(f"u_min must be <= u_max, got {lo} and {hi}")
        self.check_nu(nu)
        bound = type(self)(**self.params())
        bound._bound = {"A": A, "B": B, "c": c, "H": H, "h": h, "lo": lo, "hi": hi}
        bound._prepare()
        return bound

    @property
    def bound(self):
        return self._bound is not None

    def _prepare(self):
        """Work out what every call on the bound data reuses (a subclass may)."""

    def _key(self):  # a bound gate is equal only to itself
        return super()._key() + ((None,) if self._bound is None else (id(self),),)

    def rule(self, u_user, u_opt, agree):
        raise ArgumentError(f"the {self.name} gate needs the states: it is applied through "
                            "apply(u_user, u_opt, X) once bound (see mpc_koopman.shared.safety)")

    def __call__(self, u_user, u_opt):
        return self.rule(u_user, u_opt, None)

    agreement = __call__

    def apply(self, u_user, u_opt, X=None):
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

    def filter(self, x, u_user):
        """The input (nu,) for one system at state ``x`` whose user input is not safe."""
        raise NotImplementedError


@REGISTRY.register("safety-filter")
class SafetyFilter(StateGate):
    """The QP safety filter (module docstring).

    Parameters
    ----------
    horizon : int
        Steps N of the plan.
    weight : float
        Weight (>= 0) of the plan's later inputs' distance to the user's.
    penalty : float
        Exact-penalty weight (> 0) of the state rows' slacks.
    solver : str
        A back end of :func:`solvers.available`.
    dead_low, dead_high, nu :
        As for :class:`~mpc_koopman.shared.gates.Gate` (the agreement's signs).
    """

    name = "safety-filter"

    def __init__(self, horizon=20, weight=1e-3, penalty=1e3, solver="daqp", dead_low=None,
                 dead_high=None, nu=None):
        super().__init__(horizon, dead_low, dead_high, nu)
        self.weight = float(check_scalar(weight, "weight", low=0.0))
        self.penalty = float(check_scalar(penalty, "penalty", low=0.0, low_inclusive=False))
        if solver not in solvers.available():
            raise ArgumentError(f"solver {solver!r} is not installed; available: "
                                + ", ".join(solvers.available()))
        self.solver = solver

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
        lb = np.concatenate([np.tile(b["lo"], N), np.zeros(n_s)])
        ub = np.concatenate([np.tile(b["hi"], N), np.full(n_s, solvers.INF)])
        self._backend = solvers.get(self.solver)
        self._backend.setup(P, np.zeros(n_u + n_s), A=A, l=np.full(N * m, -solvers.INF),
                            u=self._h.copy(), lb=lb, ub=ub)
        self.last_plan = None

    def filter(self, x, u_user):
        b = self._bound
        target = np.tile(u_user, self.horizon)
        q = np.concatenate([-2.0 * self._w * target, np.full(self._n_s, self.penalty)])
        upper = self._h - self._Hx @ x - self._Hd
        if not (np.isfinite(q).all() and np.isfinite(upper).all()):
            return np.clip(u_user, b["lo"], b["hi"])
        self._backend.update(q=q, u=upper)
        res = self._backend.solve()
        if not res.status.ok or not np.isfinite(res.x).all():
            self.last_plan = None
            return np.clip(u_user, b["lo"], b["hi"])  # (never seen: the QP is always feasible)
        U = np.clip(res.x[: self._n_u], np.tile(b["lo"], self.horizon),
                    np.tile(b["hi"], self.horizon))
        self.last_plan = U.reshape(self.horizon, -1)  # the plan of the last filtered input
        return U[: len(u_user)].copy()


@REGISTRY.register("sampled-filter")
class SampledFilter(StateGate):
    """The sampling filter of the authors' follow-up (module docstring).

    Parameters
    ----------
    n : int
        Constant inputs sampled (>= 1).
    horizon : int
        Steps each is held.
    seed : int
        Seed of the samples (drawn once, at binding).
    dead_low, dead_high, nu :
        As for :class:`~mpc_koopman.shared.gates.Gate`.
    """

    name = "sampled-filter"

    def __init__(self, n=10000, horizon=30, seed=0, dead_low=None, dead_high=None, nu=None):
        super().__init__(horizon, dead_low, dead_high, nu)
        self.n = int(check_scalar(n, "n", low=1, high=10_000_000, integer=True))
        self.seed = int(check_scalar(seed, "seed", low=0, integer=True))

    def _prepare(self):
        b = self._bound
        rng = np.random.default_rng(self.seed)
        self._samples = b["lo"] + (b["hi"] - b["lo"]) * rng.random((self.n, len(b["lo"])))

    def filter(self, x, u_user):
        b = self._bound
        X0 = np.broadcast_to(x, (self.n, len(x)))
        worst = hold_violation(b["A"], b["B"], b["c"], b["H"], b["h"], X0, self._samples,
                               self.horizon)
        safe = worst <= 0.0
        if safe.any():
            distance = np.where(safe, ((self._samples - u_user) ** 2).sum(axis=1), np.inf)
            return self._samples[int(np.argmin(distance))].copy()
        return self._samples[int(np.argmin(worst))].copy()
