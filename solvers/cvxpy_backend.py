"""``"cvxpy-osqp"``, ``"cvxpy-clarabel"``: cvxpy with OSQP or Clarabel, and its settings.

One back end solves two kinds of problem, in one way (solver, settings, status map, warm
start): the generic QP of the interface, written in cvxpy with Parameters (``setup``,
``update``, ``solve``), and a cvxpy problem built elsewhere (:meth:`CvxpyBackend.solve_problem`:
the MPC's cvxpy formulation, which ``MPC(..., solver="cvxpy-osqp")`` runs on this very back
end). In the generic QP the vectors are ``cvxpy.Parameter``s, so the problem is DPP and a
re-solve only re-applies the cached parameter map instead of canonicalising again; bounds
that are infinite at setup are left out (the pattern is fixed by the interface).

The settings go to the solver through ``problem.solve``: the back end translates the generic
ones (``tol``, ``max_iter``, ``time_limit``: OSQP's and Clarabel's own time limits) and checks
the native ones against the solver's settings.
"""

import copy
import functools

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from .base import QPBackend, Status, map_status, public_attributes, try_settings

__all__ = ["CvxpyBackend", "DEFAULT_OPTIONS", "raw_status"]

# Solver options used unless overridden: tight enough to serve as a reference.
DEFAULT_OPTIONS = {
    "OSQP": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 100000, "polishing": True},
    "CLARABEL": {},
}
# The solver's names of the generic settings: tol (all of these), max_iter, time_limit.
_GENERIC = {
    "OSQP": (("eps_abs", "eps_rel"), "max_iter", "time_limit"),
    "CLARABEL": (("tol_gap_abs", "tol_gap_rel", "tol_feas"), "max_iter", "time_limit"),
}


@functools.cache
def _setting_names(solver):
    """The native settings cvxpy passes to ``solver`` ("OSQP" or "CLARABEL"), and
    ``verbose``."""
    if solver == "OSQP":
        from .osqp_backend import osqp_setting_names

        return osqp_setting_names() | {"verbose"}
    import clarabel

    return frozenset(public_attributes(clarabel.DefaultSettings())) | {"verbose"}


def _check_values(name, solver, native):
    native = {k: v for k, v in native.items() if k != "verbose"}
    if solver == "OSQP":
        from .osqp_backend import check_osqp_values

        check_osqp_values(name, native)
    else:
        import clarabel

        try_settings(name, clarabel.DefaultSettings(), native)


def raw_status(problem, options):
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

    def __init__(self, solver, **settings):
        self.solver = solver
        self.name = f"cvxpy-{solver.lower()}"
        super().__init__(**settings)
        tols, iter_name, time_name = _GENERIC[solver]
        self.options = {**DEFAULT_OPTIONS[solver]}
        if self.tol is not None:
            self.options.update(dict.fromkeys(tols, self.tol))
        if self.max_iter is not None:
            self.options[iter_name] = self.max_iter
        if self.time_limit is not None:
            self.options[time_name] = self.time_limit
        self.options.update(self.native)
        self._cold = False

    def native_settings(self):
        return _setting_names(self.solver)

    def _check_values(self, native):
        _check_values(self.name, self.solver, native)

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
        """The next solve starts cold, the generic QP's Parameters back at the vectors of
        :meth:`setup` (rebuilding the cvxpy problem would re-canonicalise); a back end that
        only solves others' problems (never set up) just starts cold."""
        self._cold = True
        if self.n is not None:
            _, q, _, l, u, lb, ub = self._problem
            self._update(q, l, u, lb, ub)
            self._keep_bounds()

    def spawn(self):
        """Another back end with these settings, as :meth:`reset` leaves this one: of the
        same generic QP after :meth:`setup`, else (a back end of others' problems) a copy
        whose next solve starts cold."""
        if self.n is not None:
            return super().spawn()
        other = copy.copy(self)
        other._cold = True
        return other

    def solve_problem(self, problem):
        """Solve the cvxpy ``problem`` (built elsewhere, DPP for speed) with this back end's
        solver and settings, warm-started from the last solve unless :meth:`reset` came in
        between.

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
            problem.solve(solver=self.solver, warm_start=warm, **self.options)
        except cp.error.SolverError:
            return cp.SOLVER_ERROR, 0
        return raw_status(problem, self.options), int(problem.solver_stats.num_iters or 0)

    def _solve(self):
        raw, iterations = self._run(self.problem)
        return self._z.value, raw, iterations
