"""``"qpsolvers:<name>"``: any solver that qpsolvers finds, through ``qpsolvers.solve_problem``.

qpsolvers has no persistent workspace, so every solve hands the whole problem over again;
the previous solution is passed as ``initvals`` (not to ProxQP, SCS, HiGHS, Clarabel and other
solvers that cannot use it). qpsolvers reports only found / not found, so a failure maps to
``Status.ERROR`` (infeasibility is not told apart) and the iteration count is -1 (unknown).

Settings. The generic ones are translated for the solvers of :data:`GENERIC` (PIQP and
ProxQP have no ``time_limit``: their iteration caps, 250 and 100 outer iterations here, bound
a solve); a solver outside that table refuses ``tol`` and ``max_iter`` and ignores
``time_limit``. The native settings are tried on a one-variable problem when the back end is
built (HiGHS, which refuses a value only by a status that qpsolvers ignores, on its options
first), so a value the solver refuses is a :class:`~solvers.errors.SettingError` then.
"""

import time
import warnings

import numpy as np
import qpsolvers
import scipy.sparse as sp

from .base import GENERIC, QPBackend, Status, brief, dense, setting_names, with_inf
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
# Solvers given no initvals: those that warn when given initvals they cannot use, and
# ProxQP and SCS (3.4 with qpsolvers 4.13 takes them: 1e-10 apart), whose answers move
# within their tolerance when warm-started (a solve would then depend on the one before it,
# and a reset or a second instance answer otherwise).
_NO_WARM_START = {"highs", "clarabel", "cvxopt", "ecos", "quadprog", "proxqp", "scs"}


class QpsolversBackend(QPBackend):
    """qpsolvers dispatch to ``solver``; settings as the module docstring says."""

    # (a failure is "time_limit" when the solver had a time limit and the solve reached it)
    STATUS_MAP = {True: Status.SOLVED, False: Status.ERROR, "time_limit": Status.TIME_LIMIT}
    takes_primal_warm_start = True

    def __init__(self, solver, **settings):
        self.solver = solver
        self.name = f"qpsolvers:{solver}"
        self.holds_dense = solver not in qpsolvers.sparse_solvers
        self._to = dense if self.holds_dense else sp.csc_matrix  # the matrices' form
        super().__init__(**settings)
        tols, iter_name, time_name = GENERIC.get(solver, ((), None, None))
        if (self.tol is not None and not tols) or (self.max_iter is not None and not iter_name):
            raise SettingError(f"{self.name}: no translation of tol or max_iter is known for "
                               "this solver; pass its own setting instead")
        self._kwargs = {**_DEFAULTS.get(solver, {}), **self._translated(solver)}
        self._timed = self.time_limit is not None and time_name is not None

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
        probe = qpsolvers.Problem(self._to(np.eye(1)), np.zeros(1), lb=-np.ones(1), ub=np.ones(1))
        try:  # (whether it solves the probe is not asked: max_iter=1 is a fine setting)
            with warnings.catch_warnings():  # a solver's notices are not its refusals
                warnings.simplefilter("ignore")
                qpsolvers.solve_problem(probe, self.solver, **native)
        except Exception as exc:  # whatever the solver raises about its settings
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise SettingError(f"{self.name}: the settings {sorted(native)} refused by the "
                               f"solver ({first})") from exc

    def _setup(self, P, q, A, l, u, lb, ub):
        self._P, self._q = self._to(P), np.array(q, dtype=float)
        self._eq = l == u
        # Inequality rows l <= A z <= u as G z <= h over the finite sides; fixed pattern.
        self._lo, self._up = ~self._eq & (l > -1e30), ~self._eq & (u < 1e30)
        A = sp.csr_matrix(A)
        self._A_eq = self._to(A[self._eq])
        self._G = self._to(sp.vstack([A[self._up], -A[self._lo]]))
        self._x0 = None

    def _update(self, q, l, u, lb, ub):  # (the bounds are read from _kept at each solve)
        if q is not None:
            self._q = np.array(q, dtype=float)

    def warm_start(self, x=None, y=None):
        if self.solver not in _NO_WARM_START:
            self._x0 = None if x is None else np.array(x, dtype=float)

    def _solve(self):
        has_eq, has_in = bool(self._eq.any()), self._G.shape[0] > 0
        l, u, lb, ub = (self._kept[key] for key in ("l", "u", "lb", "ub"))
        h = np.concatenate([u[self._up], -l[self._lo]])
        problem = qpsolvers.Problem(
            self._P, self._q,
            self._G if has_in else None, h if has_in else None,
            self._A_eq if has_eq else None, l[self._eq] if has_eq else None,
            with_inf(lb), with_inf(ub),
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
