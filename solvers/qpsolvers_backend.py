"""``"qpsolvers:<name>"``: any solver that qpsolvers finds, through ``qpsolvers.solve_problem``.

qpsolvers has no persistent workspace, so every solve hands the whole problem over again;
the previous solution is passed as ``initvals``. qpsolvers reports only found / not found,
so a failure maps to ``Status.ERROR`` (infeasibility is not told apart) and the iteration
count is -1 (unknown).
"""

import numpy as np
import qpsolvers
import scipy.sparse as sp

from .base import QPBackend, Status

__all__ = ["QpsolversBackend"]

# Tighter than the solvers' defaults so that every back end agrees with the reference.
_DEFAULTS = {
    "osqp": {"eps_abs": 1e-5, "eps_rel": 1e-5, "polishing": True, "max_iter": 20000},
    "scs": {"eps_abs": 1e-7, "eps_rel": 1e-7},
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0},
    "highs": {"output_flag": False},
}
# Solvers that warn when given initvals they cannot use.
_NO_WARM_START = {"highs", "clarabel", "cvxopt", "ecos", "quadprog"}


class QpsolversBackend(QPBackend):
    """qpsolvers dispatch to ``solver``. ``tol`` is not translated; use native settings."""

    STATUS_MAP = {True: Status.SOLVED, False: Status.ERROR}
    takes_primal_warm_start = True

    def __init__(self, solver, **settings):
        super().__init__(**settings)
        self.solver = solver
        self.name = f"qpsolvers:{solver}"

    def _setup(self, P, q, A, l, u, lb, ub):
        to = sp.csc_matrix if self.solver in qpsolvers.sparse_solvers else _dense
        self._P, self._q = to(P), np.array(q, dtype=float)
        A = np.zeros((0, self.n)) if A is None else A
        self._eq = l == u
        # Inequality rows l <= A z <= u as G z <= h over the finite sides; fixed pattern.
        self._lo, self._up = ~self._eq & (l > -1e30), ~self._eq & (u < 1e30)
        A = sp.csr_matrix(A)
        self._A_eq = to(A[self._eq])
        self._G = to(sp.vstack([A[self._up], -A[self._lo]]))
        self._l, self._u, self._lb, self._ub = l.copy(), u.copy(), _inf(lb), _inf(ub)
        self._x0 = None
        self._kwargs = {**_DEFAULTS.get(self.solver, {}), **self.native}
        if self.max_iter is not None and self.solver in ("osqp", "scs", "proxqp", "piqp"):
            self._kwargs["max_iter"] = int(self.max_iter)
        if self.time_limit is not None and self.solver in ("osqp", "highs"):
            self._kwargs["time_limit"] = float(self.time_limit)

    def _update(self, q, l, u, lb, ub):
        if q is not None:
            self._q = np.array(q, dtype=float)
        if l is not None:
            self._l = np.asarray(l, dtype=float)
        if u is not None:
            self._u = np.asarray(u, dtype=float)
        if lb is not None:
            self._lb = _inf(lb)
        if ub is not None:
            self._ub = _inf(ub)

    def warm_start(self, x=None, y=None):
        if self.solver not in _NO_WARM_START:
            self._x0 = None if x is None else np.array(x, dtype=float)

    def _solve(self):
        has_eq, has_in = bool(self._eq.any()), self._G.shape[0] > 0
        h = np.concatenate([self._u[self._up], -self._l[self._lo]])
        problem = qpsolvers.Problem(
            self._P, self._q,
            self._G if has_in else None, h if has_in else None,
            self._A_eq if has_eq else None, self._l[self._eq] if has_eq else None,
            self._lb, self._ub,
        )
        try:
            sol = qpsolvers.solve_problem(problem, self.solver, initvals=self._x0,
                                          **self._kwargs)
        except Exception:  # a third-party solver may raise anything; that is a status
            return None, False, -1
        found = bool(sol.found) and sol.x is not None
        if self.solver not in _NO_WARM_START:
            self._x0 = sol.x if found else None
        return sol.x, found, -1


def _dense(M):
    return M.toarray() if sp.issparse(M) else np.asarray(M, dtype=float)


def _inf(v):
    v = np.array(v, dtype=float)
    v[np.abs(v) >= 1e30] *= np.inf
    return v
