"""The reference formulation in cvxpy, in the original variables, built once with
Parameters for what changes between calls (DPP: a re-solve re-applies the cached parameter
map). It shares no code with the QP forms, an independent check of them.
"""

import cvxpy as cp
import numpy as np

from mpc_koopman.control.mpc.formulation import Formulation

__all__ = ["CvxpyFormulation"]


def _factor(M):
    """L with L'L = M for symmetric PSD M (eigen-decomposition; M may be singular)."""
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    return (V * np.sqrt(np.clip(w, 0.0, None))).T


class CvxpyFormulation(Formulation):
    """The problem as a DPP cvxpy problem (``cvxpy_problem``) on a back end that takes cvxpy
    problems (``backend.takes_cvxpy_problems``: the MPC refuses others); cvxpy's solvers
    warm-start by themselves, so :meth:`shift` gives no guess."""

    name = "cvxpy"

    def __init__(self, problem, backend):
        self.problem, self.backend, p = problem, backend, problem
        (nx, nu), N = p.B.shape, p.N
        X, U = cp.Variable((nx, N + 1)), cp.Variable((nu, N))
        self.x0, self.x_ref = cp.Parameter(nx), cp.Parameter(nx)
        self.u_ss, self.u_prev = cp.Parameter(nu), cp.Parameter(nu)
        self.rate0 = cp.Parameter(nu, nonneg=True)  # first-step rate bound
        ones = np.ones((1, N))
        dX = X[:, :N] - cp.reshape(self.x_ref, (nx, 1), order="F") @ ones
        dU = U - cp.reshape(self.u_ss, (nu, 1), order="F") @ ones
        cost = (cp.sum_squares(_factor(p.Q) @ dX) + cp.sum_squares(_factor(p.R) @ dU)
                + cp.sum_squares(_factor(p.P) @ (X[:, N] - self.x_ref)))
        cons = [X[:, 0] == self.x0,
                X[:, 1:] == p.A @ X[:, :N] + p.B @ U + p.c[:, None] @ ones,
                U >= p.u_min[:, None] @ ones, U <= p.u_max[:, None] @ ones]
        idx, self.S = p.bounded, None
        if len(idx) and p.soft:
            self.S = cp.Variable((len(idx), N), nonneg=True)
            cost = cost + p.slack_weight * cp.sum(self.S) + cp.sum_squares(self.S)
        for k, i in enumerate(idx):
            s_k = 0.0 if self.S is None else self.S[k]
            if np.isfinite(p.x_min[i]):
                cons.append(X[i, 1:] >= p.x_min[i] - s_k)
            if np.isfinite(p.x_max[i]):
                cons.append(X[i, 1:] <= p.x_max[i] + s_k)
        if p.du_max is not None:
            cons += [cp.abs(U[:, 0] - self.u_prev) <= self.rate0,
                     cp.abs(U[:, 1:] - U[:, :-1]) <= p.du_max[:, None] @ np.ones((1, N - 1))]
        self.X, self.U = X, U
        self.cvxpy_problem = cp.Problem(cp.Minimize(cost), cons)

    def set_reference(self, x_ref, u_ss):
        self.x_ref.value, self.u_ss.value = x_ref, u_ss

    def update(self, x, u_prev=None, rate0=None):
        self.x0.value = x
        if self.problem.du_max is not None:
            self.u_prev.value, self.rate0.value = u_prev, rate0

    def solve(self):
        return self.backend.solve_problem(self.cvxpy_problem)

    def first_input(self):
        return self.U.value[:, 0].copy()

    def plan(self):
        s = np.zeros((self.problem.N, 0)) if self.S is None else self.S.value.T
        return self.U.value.T, self.X.value.T, s

    def reset(self):
        self.backend.reset()  # the next solve cold

    forget = reset

    def spawn(self):
        return CvxpyFormulation(self.problem, self.backend.spawn())
