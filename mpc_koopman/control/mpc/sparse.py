"""The sparse QP: z = (e_1 .. e_N, v_0 .. v_{N-1}, s_1 .. s_N), the variables of
:mod:`~mpc_koopman.control.mpc.condensed`, the dynamics as equality rows

    e_{t+1} - A e_t - B v_t = d   (t = 0: the right side is A e_0 + d)
    x_min - x_ref - s <= e_t[idx] <= x_max - x_ref + s,  s >= 0   (soft; s = 0 hard)

and the cost + w1 sum(s) + sum(s**2). H and A are sparse; per step only the first equality
block (and the first rate rows) change. The form of an MPC with state bounds on a back end
that holds its matrices sparse (OSQP, PIQP, Clarabel, ...).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mpc_koopman.control.mpc.condensed import CondensedQP

__all__ = ["SparseQP"]


class SparseQP(CondensedQP):
    """The sparse form (parameters as :class:`~mpc_koopman.control.mpc.condensed.CondensedQP`, any
    state bounds); without state bounds it has the dynamics rows only."""

    name = "sparse"

    def _soft_rows(self):
        return False  # (the slacks are variables here, whatever the back end)

    def _build(self):
        p, N, nx, nu, nb, ns = self.problem, self.N, self.nx, self.nu, len(self.idx), self.n_slack
        self.n = N * (nx + nu) + ns
        cost = [sp.kron(sp.eye(N - 1), p.Q), sp.csc_matrix(p.P), sp.kron(sp.eye(N), p.R)]
        self.H = 2.0 * sp.block_diag(cost + ([sp.eye(ns)] if ns else []), format="csc")
        self.q = np.concatenate([np.zeros(N * (nx + nu)), np.full(ns, float(p.slack_weight))])
        dyn = sp.hstack([sp.eye(N * nx) - sp.kron(sp.eye(N, k=-1), p.A),
                         -sp.kron(sp.eye(N), p.B), sp.csc_matrix((N * nx, ns))])
        sel = sp.kron(sp.eye(N), sp.eye(nx, format="csr")[self.idx])
        zeros_u = sp.csc_matrix((N * nb, N * nu))
        if self.soft:  # x_min - s <= x <= x_max + s as two one-sided row blocks
            state = [sp.hstack([sel, zeros_u, sp.eye(ns)]), sp.hstack([sel, zeros_u, -sp.eye(ns)])]
        else:
            state = [sp.hstack([sel, zeros_u])]
        rate = [] if self._D is None else [sp.hstack([sp.csc_matrix((N * nu, N * nx)), self._D,
                                                      sp.csc_matrix((N * nu, ns))])]
        self.A_con = sp.vstack([dyn, *state, *rate], format="csc")
        self._v = slice(N * nx, N * (nx + nu))

    def _reference_vectors(self, box_lo, box_hi):
        N, ns, inf = self.N, self.n_slack, np.inf
        self.lb = np.concatenate([np.full(N * self.nx, -inf), box_lo, np.zeros(ns)])
        self.ub = np.concatenate([np.full(N * self.nx, inf), box_hi, np.full(ns, inf)])
        lo = np.tile(self.x_min - self.x_ref[self.idx], N)
        hi = np.tile(self.x_max - self.x_ref[self.idx], N)
        if self.soft:
            lo, hi = np.concatenate([lo, np.full_like(hi, -inf)]), np.concatenate(
                [np.full_like(lo, inf), hi])
        rl, ru = self._rate_rows() if self._D is not None else ([], [])
        dyn = np.tile(self.d, N)
        self.l, self.u = np.concatenate([dyn, lo, rl]), np.concatenate([dyn, hi, ru])

    def _step_vectors(self, e0):
        self.l[: self.nx] = self.problem.A @ e0 + self.d
        self.u[: self.nx] = self.l[: self.nx]
        return {"l": self.l, "u": self.u}

    def _split(self, z):
        if len(z) < self.n:
            return super()._split(z)
        return z[: self.N * self.nx], z[self.N * (self.nx + self.nu):].reshape(self.N, -1)

    def shift(self) -> np.ndarray | None:
        z, N, nx, nu, p = self.z, self.N, self.nx, self.nu, self.problem
        if z is None or len(z) < self.n:  # (after the shortcut the states are not held)
            return None
        out, k = np.empty_like(z), N * (nx + nu)
        E, V, S = z[: N * nx], z[N * nx:k], z[k:]
        out[: N * nx - nx], out[N * nx - nx:N * nx] = E[nx:], p.A @ E[-nx:] + p.B @ V[-nu:] + self.d
        out[N * nx:k - nu], out[k - nu:k] = V[nu:], V[-nu:]
        if len(S):
            nb = len(S) // N
            out[k:-nb], out[-nb:] = S[nb:], 0.0
        return out
