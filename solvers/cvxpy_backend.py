"""``"cvxpy-osqp"``, ``"cvxpy-clarabel"``: the generic QP written in cvxpy with Parameters.

The vectors are ``cvxpy.Parameter``s, so the problem is DPP and a re-solve only re-applies
the cached parameter map instead of canonicalising again. Bounds that are infinite at setup
are left out (the pattern is fixed by the interface).
"""

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from .base import QPBackend, Status

__all__ = ["CvxpyBackend", "DEFAULT_OPTIONS"]

# Solver options used unless overridden: tight enough to serve as a reference.
DEFAULT_OPTIONS = {
    "OSQP": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 100000, "polishing": True},
    "CLARABEL": {},
}


class CvxpyBackend(QPBackend):
    """cvxpy with ``solver`` (``"OSQP"`` or ``"CLARABEL"``), the problem compiled once."""

    STATUS_MAP = {
        cp.OPTIMAL: Status.SOLVED,
        cp.OPTIMAL_INACCURATE: Status.SOLVED_INACCURATE,
        cp.INFEASIBLE: Status.INFEASIBLE,
        cp.INFEASIBLE_INACCURATE: Status.INFEASIBLE,
        cp.UNBOUNDED: Status.UNBOUNDED,
        cp.UNBOUNDED_INACCURATE: Status.UNBOUNDED,
        cp.USER_LIMIT: Status.MAX_ITER,
        cp.SOLVER_ERROR: Status.ERROR,
    }

    def __init__(self, solver, **settings):
        super().__init__(**settings)
        self.solver = solver
        self.name = f"cvxpy-{solver.lower()}"

    def _setup(self, P, q, A, l, u, lb, ub):
        n = self.n
        z = cp.Variable(n)
        self._q = cp.Parameter(n, value=q)
        cons = []
        self._rows = {}
        A = sp.csr_matrix((0, n)) if A is None else sp.csr_matrix(A)
        eq = l == u
        masks = {"eq": eq, "lo": ~eq & (l > -1e30), "up": ~eq & (u < 1e30),
                 "lb": lb > -1e30, "ub": ub < 1e30}
        for key, mask in masks.items():
            if not mask.any():
                continue
            src = {"eq": l, "lo": l, "up": u, "lb": lb, "ub": ub}[key]
            par = cp.Parameter(int(mask.sum()), value=src[mask])
            expr = A[mask] @ z if key in ("eq", "lo", "up") else z[np.flatnonzero(mask)]
            cons.append({"eq": expr == par, "lo": expr >= par, "up": expr <= par,
                         "lb": expr >= par, "ub": expr <= par}[key])
            self._rows[key] = (mask, par)
        objective = 0.5 * cp.quad_form(z, cp.psd_wrap(P)) + self._q @ z
        self._z, self.problem = z, cp.Problem(cp.Minimize(objective), cons)
        self._opts = {**DEFAULT_OPTIONS.get(self.solver, {}), **self.native}
        if self.max_iter is not None:
            self._opts["max_iter"] = int(self.max_iter)
        if self.time_limit is not None and self.solver == "OSQP":
            self._opts["time_limit"] = float(self.time_limit)

    def _update(self, q, l, u, lb, ub):
        if q is not None:
            self._q.value = q
        for key, src in (("eq", l), ("lo", l), ("up", u), ("lb", lb), ("ub", ub)):
            if src is not None and key in self._rows:
                mask, par = self._rows[key]
                par.value = np.asarray(src, dtype=float)[mask]

    def warm_start(self, x=None, y=None):
        if x is not None:
            self._z.value = np.asarray(x, dtype=float)

    def reset(self):
        """The next solve starts cold (rebuilding the cvxpy problem would re-canonicalise)."""
        self._cold = True

    def _solve(self):
        warm, self._cold = not getattr(self, "_cold", False), False
        try:
            self.problem.solve(solver=self.solver, warm_start=warm, **self._opts)
        except cp.error.SolverError:
            return None, cp.SOLVER_ERROR, 0
        stats = self.problem.solver_stats
        return self._z.value, self.problem.status, (stats.num_iters or 0)
