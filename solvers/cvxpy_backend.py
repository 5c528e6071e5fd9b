"""``"cvxpy-osqp"``, ``"cvxpy-clarabel"``: cvxpy with OSQP or Clarabel, and its settings.

One back end solves two kinds of problem, in one way (solver, settings, status map, warm
start): the generic QP of the interface, and a cvxpy problem built elsewhere
(:meth:`CvxpyBackend.solve_problem`: the MPC's cvxpy formulation, which
``MPC(..., solver="cvxpy-osqp")`` runs on this very back end). In the generic QP the vectors
are ``cvxpy.Parameter``s, so the problem is DPP and a re-solve only re-applies the cached
parameter map instead of canonicalising again; bounds that are infinite at setup are left
out. The settings go to the solver through ``problem.solve`` (``time_limit``: its own).
"""

from __future__ import annotations

import copy
import warnings
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from solvers.base import QPBackend, Status, map_status, try_settings
from solvers.wrapped import generic_names, setting_names

__all__ = ["CvxpyBackend", "DEFAULT_OPTIONS", "raw_status"]

# Solver options used unless overridden: tight enough to serve as a reference.
DEFAULT_OPTIONS = {
    "OSQP": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 100000, "polishing": True},
    "CLARABEL": {},
}


def raw_status(problem: Any, options: dict[str, Any]) -> Any:
    """cvxpy's status of the solved ``problem``, its "user_limit" (iterations and time alike)
    told apart: "time_limit" when ``options`` set a time limit and the solver's own solve
    time reached it."""
    limit = options.get("time_limit")
    seconds = problem.solver_stats.solve_time
    if (problem.status == cp.USER_LIMIT and limit is not None and seconds is not None
            and seconds >= limit):
        return "time_limit"
    return problem.status


class CvxpyBackend(QPBackend):
    """cvxpy with ``solver`` (``"OSQP"`` or ``"CLARABEL"``), each problem compiled once.

    Attributes
    ----------
    options : dict
        The keyword arguments for ``problem.solve``: :data:`DEFAULT_OPTIONS`, then the
        generic settings under the solver's names, then the native ones.
    """

    holds_dense = False
    takes_cvxpy_problems = True
    STATUS_MAP = {
        cp.OPTIMAL: Status.SOLVED,
        cp.OPTIMAL_INACCURATE: Status.SOLVED_INACCURATE,
        cp.INFEASIBLE: Status.INFEASIBLE,
        cp.INFEASIBLE_INACCURATE: Status.INFEASIBLE,
        cp.UNBOUNDED: Status.UNBOUNDED,
        cp.UNBOUNDED_INACCURATE: Status.UNBOUNDED,
        cp.USER_LIMIT: Status.MAX_ITER,
        cp.SOLVER_ERROR: Status.ERROR,
        "time_limit": Status.TIME_LIMIT,  # see raw_status
    }

    def __init__(self, solver: str, **settings: Any) -> None:
        self.solver = solver
        self.name = f"cvxpy-{solver.lower()}"
        self.generic_names = generic_names(solver.lower()) or ((), None, None)
        super().__init__(**settings)
        self.options = {**DEFAULT_OPTIONS[solver], **self._translated()}
        self._cold = False

    def native_settings(self) -> frozenset[str] | None:
        return setting_names(self.solver.lower())

    def _check_values(self, native):
        native = {k: v for k, v in native.items() if k != "verbose"}
        if self.solver == "OSQP":
            from solvers.osqp_backend import check_osqp_values

            check_osqp_values(self.name, native)
        else:
            import clarabel

            try_settings(self.name, clarabel.DefaultSettings(), native)

    def _setup(self, P, q, A, l, u, lb, ub):
        z = cp.Variable(self.n)
        self._q = cp.Parameter(self.n)
        cons = []
        self._rows = {}
        A = sp.csr_matrix(A)
        eq = l == u
        masks = {"eq": eq, "lo": ~eq & (l > -1e30), "up": ~eq & (u < 1e30),
                 "lb": lb > -1e30, "ub": ub < 1e30}
        for key, mask in masks.items():
            if mask.any():
                par = cp.Parameter(int(mask.sum()))
                expr = A[mask] @ z if key in ("eq", "lo", "up") else z[np.flatnonzero(mask)]
                cons.append({"eq": expr == par, "lo": expr >= par, "up": expr <= par,
                             "lb": expr >= par, "ub": expr <= par}[key])
                self._rows[key] = (mask, par)
        self._update(q, l, u, lb, ub)  # the Parameters' values
        objective = 0.5 * cp.quad_form(z, cp.psd_wrap(P)) + self._q @ z
        self._z, self.problem = z, cp.Problem(cp.Minimize(objective), cons)

    def _update(self, q, l, u, lb, ub):
        if q is not None:
            self._q.value = q
        for key, src in (("eq", l), ("lo", l), ("up", u), ("lb", lb), ("ub", ub)):
            if src is not None and key in self._rows:
                mask, par = self._rows[key]
                par.value = np.asarray(src, dtype=float)[mask]

    def warm_start(self, x: np.ndarray | None = None, y: np.ndarray | None = None) -> None:
        if x is not None:
            self._z.value = np.asarray(x, dtype=float)

    def reset(self) -> None:
        """The next solve starts cold, the generic QP's Parameters back at the vectors of
        :meth:`setup` (rebuilding the cvxpy problem would re-canonicalise); a back end that
        only solves others' problems (never set up) just starts cold."""
        self._cold = True
        if self.n is not None:
            _, q, _, l, u, lb, ub = self._problem
            self._update(q, l, u, lb, ub)
            self._keep_bounds()

    def spawn(self) -> QPBackend:
        """Another back end with these settings, as :meth:`reset` leaves this one: of the
        same generic QP after :meth:`setup`, else (a back end of others' problems) a copy
        whose next solve starts cold."""
        if self.n is not None:
            return super().spawn()
        other = copy.copy(self)
        other._cold = True
        return other

    def solve_problem(self, problem: Any) -> tuple[Status, int]:
        """Solve the cvxpy ``problem`` (built elsewhere, DPP for speed) with this back end's
        solver and settings, warm-started from the last solve unless :meth:`reset` came since.

        Returns
        -------
        status : Status
        iterations : int
        """
        raw, iterations = self._run(problem)
        return map_status(self.STATUS_MAP, raw), iterations

    def _run(self, problem):
        """(native status, iterations) of solving ``problem``."""
        warm, self._cold = not self._cold, False
        try:
            with warnings.catch_warnings():  # (cvxpy's "may be inaccurate": the status says so)
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                problem.solve(solver=self.solver, warm_start=warm, **self.options)
        except cp.error.SolverError:
            return cp.SOLVER_ERROR, 0
        return raw_status(problem, self.options), int(problem.solver_stats.num_iters or 0)

    def _solve(self):
        raw, iterations = self._run(self.problem)
        return self._z.value, raw, iterations
