"""The reference formulation of the MPC in cvxpy, in the original (not deviation) variables.

Built once with ``cvxpy.Parameter`` for everything that changes between calls (state,
reference, steady-state input, previous input), so the problem is DPP: a re-solve re-applies
the cached parameter map and does not canonicalise again. It shares no code with
:mod:`mpc_koopman.qp_build`, which makes it an independent check of the condensed and sparse
QPs the other back ends solve.
"""

import cvxpy as cp
import numpy as np

from solvers.base import Status
from solvers.cvxpy_backend import DEFAULT_OPTIONS, CvxpyBackend, raw_status

__all__ = ["CvxpyMPC"]


def _factor(M):
    """L with L'L = M for symmetric PSD M (eigen-decomposition; M may be singular)."""
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    return (V * np.sqrt(np.clip(w, 0.0, None))).T


class CvxpyMPC:
    """The MPC problem as a DPP cvxpy problem.

    Parameters
    ----------
    model : LinearModel
    Q, R, P : ndarray
        Stage weights (nx, nx), (nu, nu); terminal weight (nx, nx) (zeros for none).
    N : int
    u_min, u_max : ndarray, (nu,)
    x_min, x_max : ndarray, (nx,) or None
    du_max : ndarray, (nu,) or None
    soft : bool
    slack_weight : float
    solver : {"OSQP", "CLARABEL"}
    options : dict, optional
        The keyword arguments of ``problem.solve`` for the solver, as checked and translated
        by :class:`solvers.cvxpy_backend.CvxpyBackend` (its ``options``); default
        :data:`~solvers.cvxpy_backend.DEFAULT_OPTIONS`.

    Attributes
    ----------
    problem : cvxpy.Problem
    """

    def __init__(self, model, Q, R, P, N, u_min, u_max, x_min=None, x_max=None, du_max=None,
                 soft=True, slack_weight=1e3, solver="OSQP", options=None):
        nx, nu = model.nx, model.nu
        self.solver = solver
        self.options = dict(DEFAULT_OPTIONS[solver] if options is None else options)
        X, U = cp.Variable((nx, N + 1)), cp.Variable((nu, N))
        self.x0, self.x_ref = cp.Parameter(nx), cp.Parameter(nx)
        self.u_ss, self.u_prev = cp.Parameter(nu), cp.Parameter(nu)
        self.rate0 = cp.Parameter(nu, nonneg=True)  # first-step rate bound
        ones = np.ones((1, N))
        dX = X[:, :N] - cp.reshape(self.x_ref, (nx, 1), order="F") @ ones
        dU = U - cp.reshape(self.u_ss, (nu, 1), order="F") @ ones
        cost = (cp.sum_squares(_factor(Q) @ dX) + cp.sum_squares(_factor(R) @ dU)
                + cp.sum_squares(_factor(P) @ (X[:, N] - self.x_ref)))
        cons = [X[:, 0] == self.x0,
                X[:, 1:] == model.A @ X[:, :N] + model.B @ U + model.c[:, None] @ ones,
                U >= u_min[:, None] @ ones, U <= u_max[:, None] @ ones]
        self.S = None
        if x_min is not None or x_max is not None:
            lo = np.full(nx, -np.inf) if x_min is None else x_min
            hi = np.full(nx, np.inf) if x_max is None else x_max
            idx = np.flatnonzero(np.isfinite(lo) | np.isfinite(hi))
            Xb = X[idx, 1:]
            if soft:
                self.S = cp.Variable((len(idx), N), nonneg=True)
                cost = cost + slack_weight * cp.sum(self.S) + cp.sum_squares(self.S)
                slack = self.S
            else:
                slack = 0.0
            for k, i in enumerate(idx):
                if np.isfinite(lo[i]):
                    cons.append(Xb[k] >= lo[i] - (slack[k] if soft else 0.0))
                if np.isfinite(hi[i]):
                    cons.append(Xb[k] <= hi[i] + (slack[k] if soft else 0.0))
        if du_max is not None:
            cons += [cp.abs(U[:, 0] - self.u_prev) <= self.rate0,
                     cp.abs(U[:, 1:] - U[:, :-1]) <= du_max[:, None] @ np.ones((1, N - 1))]
        self.du_max = du_max
        self.X, self.U = X, U
        self.problem = cp.Problem(cp.Minimize(cost), cons)
        self._cold = False

    def reset(self):
        """Start the next solve cold (no warm start from the previous solution)."""
        self._cold = True

    def solve(self, x0, x_ref, u_ss, u_prev=None, rate0=None):
        """Solve at state ``x0`` (nx,) for ``x_ref`` (nx,) with steady input ``u_ss`` (nu,).

        With a rate limit, |u_0 - u_prev| <= rate0 ((nu,) each).

        Returns
        -------
        status : solvers.Status
        iterations : int
        """
        self.x0.value, self.x_ref.value, self.u_ss.value = x0, x_ref, u_ss
        if self.du_max is not None:
            self.u_prev.value, self.rate0.value = u_prev, rate0
        warm, self._cold = not self._cold, False
        try:
            self.problem.solve(solver=self.solver, warm_start=warm, **self.options)
        except cp.error.SolverError:
            return Status.ERROR, 0
        status = CvxpyBackend.STATUS_MAP.get(raw_status(self.problem, self.options),
                                             Status.ERROR)
        return status, int(self.problem.solver_stats.num_iters or 0)

    def plan(self):
        """The last solution: inputs (N, nu), states (N+1, nx), slacks (N, nb)."""
        s = np.zeros((self.U.shape[1], 0)) if self.S is None else self.S.value.T
        return self.U.value.T, self.X.value.T, s
