"""``"qpsolvers:<name>"``: any solver that qpsolvers finds, through ``qpsolvers.solve_problem``.

qpsolvers has no persistent workspace, so every solve hands the whole problem over again;
the previous solution is passed as ``initvals`` (not to ProxQP, HiGHS, Clarabel and other
solvers that cannot use it). qpsolvers reports only found / not found,
so a failure maps to ``Status.ERROR`` (infeasibility is not told apart) and the iteration
count is -1 (unknown).

Settings. For the solvers of :data:`GENERIC` the generic ``tol``, ``max_iter`` and
``time_limit`` are translated to the solver's own names; ``time_limit`` has no counterpart
in PIQP and ProxQP, whose iteration caps (250; 100 outer iterations here) bound a solve
instead. A solver outside that table takes no ``tol`` or ``max_iter`` (refused) and ignores
``time_limit``. Native settings are checked by name where the solver can list them, and
every set of native settings is tried on a one-variable problem when the back end is built
(HiGHS, which refuses a value only by a status that qpsolvers ignores, has each value tried
on its options first), so a name or a value the solver refuses is a
:class:`~solvers.errors.SettingError` then, never a failure of every solve.
"""

import functools
import inspect
import re
import time
import warnings

import numpy as np
import qpsolvers
import scipy.sparse as sp

from .base import QPBackend, Status, brief, public_attributes
from .errors import SettingError

__all__ = ["QpsolversBackend", "GENERIC"]

# Tighter than the solvers' defaults so that every back end agrees with the reference; and
# iteration caps where the solver's own let a solve run for minutes.
_DEFAULTS = {
    "osqp": {"eps_abs": 1e-5, "eps_rel": 1e-5, "polishing": True, "max_iter": 20000},
    "scs": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 20000},
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "max_iter": 100},
    "highs": {"output_flag": False, "qp_iteration_limit": 10000},
}
#: solver -> (its settings that ``tol`` sets, its ``max_iter``, its ``time_limit`` or None)
GENERIC = {
    "osqp": (("eps_abs", "eps_rel"), "max_iter", "time_limit"),
    "scs": (("eps_abs", "eps_rel"), "max_iters", "time_limit_secs"),
    "proxqp": (("eps_abs", "eps_rel"), "max_iter", None),
    "piqp": (("eps_abs", "eps_rel"), "max_iter", None),
    "clarabel": (("tol_gap_abs", "tol_gap_rel", "tol_feas"), "max_iter", "time_limit"),
    "daqp": (("primal_tol",), "iter_limit", "time_limit"),
    "highs": (("primal_feasibility_tolerance", "dual_feasibility_tolerance"),
              "qp_iteration_limit", "time_limit"),
}
# Solvers given no initvals: those that warn when given initvals they cannot use, and
# ProxQP, whose answer moves within its tolerance when warm-started (a solve would then
# depend on the one before it, and a reset or a second instance answer otherwise).
_NO_WARM_START = {"highs", "clarabel", "cvxopt", "ecos", "quadprog", "proxqp"}


@functools.cache
def setting_names(solver):
    """The native settings ``solver`` takes through qpsolvers (and qpsolvers' ``verbose``),
    or None when the solver cannot list them (SCS, and solvers this module does not know)."""
    if solver == "osqp":
        from .osqp_backend import osqp_setting_names

        names = osqp_setting_names()
    elif solver == "daqp":
        import daqp

        taken = {"H", "f", "A", "bupper", "blower", "sense", "primal_start"}
        names = set(inspect.signature(daqp.solve).parameters) - taken
    elif solver == "piqp":
        from .piqp_backend import piqp_setting_names

        names = piqp_setting_names() | {"backend"}
    elif solver == "proxqp":
        import proxsuite

        # the keywords of proxsuite's one-shot solve, as its signature in the docstring says
        doc = proxsuite.proxqp.dense.solve.__doc__
        names = set(re.findall(r"(\w+): [^=,]+ = ", doc)) - {"x", "y", "z"} | {"backend"}
    elif solver == "clarabel":
        import clarabel

        names = public_attributes(clarabel.DefaultSettings())
    elif solver == "highs":
        import highspy

        names = public_attributes(highspy.HighsOptions())
    else:
        return None
    return frozenset(names) | {"verbose"}


class QpsolversBackend(QPBackend):
    """qpsolvers dispatch to ``solver``; settings as the module docstring says."""

    # (a failure is "time_limit" when the solver had a time limit and the solve reached it)
    STATUS_MAP = {True: Status.SOLVED, False: Status.ERROR, "time_limit": Status.TIME_LIMIT}
    takes_primal_warm_start = True

    def __init__(self, solver, **settings):
        self.solver = solver
        self.name = f"qpsolvers:{solver}"
        self.holds_dense = solver not in qpsolvers.sparse_solvers
        super().__init__(**settings)
        self._kwargs = {**_DEFAULTS.get(self.solver, {})}
        tols, iter_name, time_name = GENERIC.get(solver, ((), None, None))
        if (self.tol is not None and not tols) or (self.max_iter is not None and not iter_name):
            raise SettingError(f"{self.name}: no translation of tol or max_iter is known for "
                               "this solver; pass its own setting instead")
        if self.tol is not None:
            self._kwargs.update(dict.fromkeys(tols, self.tol))
        if self.max_iter is not None:
            self._kwargs[iter_name] = self.max_iter
        self._timed = self.time_limit is not None and time_name is not None
        if self._timed:
            self._kwargs[time_name] = self.time_limit
        self._kwargs.update(self.native)

    def native_settings(self):
        return setting_names(self.solver)

    def _check_values(self, native):
        if not native:
            return
        if self.solver == "highs":  # HiGHS refuses by a status, which qpsolvers ignores
            import highspy

            scratch = highspy.Highs()
            scratch.setOptionValue("output_flag", False)
            for key, value in native.items():
                if scratch.setOptionValue(key, value) != highspy.HighsStatus.kOk:
                    raise SettingError(f"{self.name}: setting {key} = {brief(value)} refused "
                                       "by the solver")
        # the problem the settings are tried on: min 0.5 z^2 subject to -1 <= z <= 1
        to = _dense if self.holds_dense else sp.csc_matrix
        probe = qpsolvers.Problem(to(np.eye(1)), np.zeros(1), lb=-np.ones(1), ub=np.ones(1))
        try:  # (whether it solves the probe is not asked: max_iter=1 is a fine setting)
            with warnings.catch_warnings():  # a solver's notices are not its refusals
                warnings.simplefilter("ignore")
                qpsolvers.solve_problem(probe, self.solver, **native)
        except Exception as exc:  # whatever the solver raises about its settings
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise SettingError(f"{self.name}: the settings {sorted(native)} refused by the "
                               f"solver ({first})") from exc

    def _setup(self, P, q, A, l, u, lb, ub):
        to = _dense if self.holds_dense else sp.csc_matrix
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

    def _update(self, q, l, u, lb, ub):
        if q is not None:
            self._q = np.array(q, dtype=float)
        if l is not None:
            self._l = np.array(l, dtype=float)
        if u is not None:
            self._u = np.array(u, dtype=float)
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
        t0 = time.perf_counter()
        try:
            sol = qpsolvers.solve_problem(problem, self.solver, initvals=self._x0,
                                          **self._kwargs)
        except Exception:  # a third-party solver may raise anything; that is a status
            return None, False, -1
        found = bool(sol.found) and sol.x is not None
        if self.solver not in _NO_WARM_START:
            self._x0 = sol.x if found else None
        if not found and self._timed and time.perf_counter() - t0 >= self.time_limit:
            return sol.x, "time_limit", -1
        return sol.x, found, -1


def _dense(M):
    return M.toarray() if sp.issparse(M) else np.asarray(M, dtype=float)


def _inf(v):
    v = np.array(v, dtype=float)
    v[np.abs(v) >= 1e30] *= np.inf
    return v
