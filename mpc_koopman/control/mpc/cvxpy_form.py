"""The reference formulation in cvxpy, in the original variables, built once with
Parameters for what changes between calls (DPP: a re-solve re-applies the cached parameter
map). It shares no code with the QP forms, an independent check of them.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from mpc_koopman.control.mpc.formulation import Formulation, MPCProblem
from solvers import Status
from solvers.base import QPBackend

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

    def __init__(self, problem: MPCProblem, backend: QPBackend) -> None:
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

    def set_reference(self, x_ref: np.ndarray, u_ss: np.ndarray) -> None:
        self.x_ref.value, self.u_ss.value = x_ref, u_ss

    def update(self, x: np.ndarray, u_prev: np.ndarray | None = None,
               rate0: np.ndarray | None = None) -> None:
        self.x0.value = x
        if self.problem.du_max is not None:
            self.u_prev.value, self.rate0.value = u_prev, rate0

    def solve(self) -> tuple[Status, int]:
        status, iterations = self.backend.solve_problem(self.cvxpy_problem)
        return status, iterations

    def first_input(self) -> np.ndarray:
        return np.array(self.U.value)[:, 0]

    def plan(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.zeros((self.problem.N, 0)) if self.S is None else np.array(self.S.value).T
        return np.array(self.U.value).T, np.array(self.X.value).T, s

    def reset(self) -> None:
        self.backend.reset()  # the next solve cold

    forget = reset

    def spawn(self) -> CvxpyFormulation:
        return CvxpyFormulation(self.problem, self.backend.spawn())
