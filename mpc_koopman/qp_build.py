"""The MPC's QP in deviation variables, condensed (inputs only) or sparse (states and inputs).

With e_t = x_t - x_ref, v_t = u_t - u_ss and d = A x_ref + B u_ss + c - x_ref (zero when
u_ss holds x_ref exactly) the model is e_{t+1} = A e_t + B v_t + d, and the cost is

    sum_{t=1}^{N-1} e_t' Q e_t + e_N' P e_N + sum_{t=0}^{N-1} v_t' R v_t
      (+ w1 * sum(s) + sum(s**2) for the slacks s >= 0 of soft state bounds)

(the t = 0 state term is a constant and is left out). Both forms are written as
``0.5 z' H z + q' z`` with ``l <= A z <= u`` and ``lb <= z <= ub`` for :mod:`solvers`:

condensed, z = (v_0 .. v_{N-1})
    The states are eliminated, E = Sx e_0 + Su v + Sd d; H is dense. Used when there are no
    state bounds.
sparse, z = (e_1 .. e_N, v_0 .. v_{N-1}, s_1 .. s_N)
    The dynamics are equality rows; H and A are sparse. Used with state bounds.

Matrices are built once; per step only ``q`` (condensed) or the first equality block
(sparse), and the rate-limit row of v_0, change. The reference enters through vectors
computed once per reference (:meth:`MPCQP.set_reference`).
"""

import numpy as np
import scipy.linalg
import scipy.sparse as sp

__all__ = ["MPCQP", "prediction_matrices", "qp_sizes", "qp_bytes"]

_INF = np.inf


def prediction_matrices(A, B, N):
    """Stacked predictions E = Sx e_0 + Su v + Sd d over t = 1..N.

    Returns
    -------
    Sx : ndarray, (N*nx, nx)
    Su : ndarray, (N*nx, N*nu)
    Sd : ndarray, (N*nx, nx)
    """
    nx, nu = B.shape
    powers = [np.eye(nx)]
    for _ in range(N):
        powers.append(A @ powers[-1])
    Sx = np.vstack(powers[1:])
    Su = np.zeros((N, nx, N, nu))  # block (i, j) = A^(i-j) B for j <= i
    for k in range(N):  # the k-th block sub-diagonal, i - j = k
        i = np.arange(k, N)
        Su[i, :, i - k, :] = powers[k] @ B
    Sd = np.vstack(np.cumsum(powers[:N], axis=0))
    return Sx, Su.reshape(N * nx, N * nu), Sd


def qp_sizes(nx, nu, N, n_bounded=0, rate_limit=False, soft=True):
    """(n, m): variables and constraint rows of the QP :class:`MPCQP` builds.

    Condensed (``n_bounded == 0``): n = N nu, m = N nu with a rate limit (else 0). Sparse:
    n = N (nx + nu) (+ N n_bounded slacks when soft), m = N nx dynamics rows, 2 N n_bounded
    (soft) or N n_bounded (hard) state-bound rows, and N nu rate rows.
    """
    rate = N * nu if rate_limit else 0
    if not n_bounded:
        return N * nu, rate
    n = N * (nx + nu) + (N * n_bounded if soft else 0)
    return n, N * nx + (2 if soft else 1) * N * n_bounded + rate


def qp_bytes(nx, nu, N, n_bounded=0, rate_limit=False, soft=True, dense=True):
    """Upper estimate of the memory, in bytes, that building and solving the QP takes.

    8 bytes times the sum of what every form builds: 3 N^2 nx nu (Su, Su' Q and a product
    of that size), 3 (N nu)^2 (the condensed Hessian, its Cholesky factor, a temporary),
    8 N nx^2 (the powers of A, Sx, Sd, the stacked weights; the sparse form's block
    diagonals), 4 N nx nu (F, G and the unconstrained law); and of what the back end holds:
    3 (2n + m)^2 for one that holds the QP ``dense`` (DAQP, ProxQP: the matrices, the bounds
    as rows, the KKT system and its factorisation), for a sparse one 3 (n + m)^2 in the
    condensed form (whose Hessian is dense) and nothing more in the sparse form; (n, m) from
    :func:`qp_sizes`. Vectors, O(N (nx + nu)), are left out.
    """
    n, m = qp_sizes(nx, nu, N, n_bounded, rate_limit, soft)
    if dense:
        solver = 3 * (2 * n + m) ** 2
    else:
        solver = 0 if n_bounded else 3 * (n + m) ** 2
    built = 3 * N * N * nx * nu + 3 * (N * nu) ** 2 + 8 * N * nx * nx + 4 * N * nx * nu
    return 8 * (built + solver)


class MPCQP:
    """The QP data of one MPC problem.

    Parameters
    ----------
    A : ndarray, (nx, nx)
    B : ndarray, (nx, nu)
    Q : ndarray, (nx, nx)
    R : ndarray, (nu, nu)
    P : ndarray, (nx, nx)
        Terminal weight (zeros for none).
    N : int
        Horizon.
    u_min, u_max : ndarray, (nu,)
        Input box (+-inf allowed).
    x_min, x_max : ndarray, (nx,) or None
        State box; None for none (then the condensed form is used).
    du_max : ndarray, (nu,) or None
        Rate limit |u_t - u_{t-1}| <= du_max, the first step against the previous input.
    soft : bool
        State bounds with slacks (exact penalty) or hard.
    slack_weight : float
        Linear weight ``w1`` of the slacks.

    Attributes
    ----------
    form : {"condensed", "sparse"}
    H, A_con : the QP matrices (dense for condensed, CSC for sparse; ``A_con`` may be None)
    Kc : ndarray, (N*nu, nx)
        Unconstrained optimum v* = -(Kc e_0 + kd).
    n_slack : int
        Number of slack variables (N times the number of bounded states, or 0).
    """

    def __init__(self, A, B, Q, R, P, N, u_min, u_max, x_min=None, x_max=None, du_max=None,
                 soft=True, slack_weight=1e3):
        nx, nu = B.shape
        self.nx, self.nu, self.N = nx, nu, N
        self.A, self.B = A, B
        self.u_min, self.u_max = u_min, u_max
        self.du_max = du_max
        self.Sx, self.Su, self.Sd = prediction_matrices(A, B, N)
        # Su' blockdiag(Q, .., Q, P), block-column by block-column (the block diagonal
        # matrix itself, (N nx)^2, is never formed)
        weights = np.stack([Q] * (N - 1) + [P])  # (N, nx, nx)
        Su3 = self.Su.reshape(N, nx, N * nu)
        SuQ = np.matmul(Su3.transpose(0, 2, 1), weights).transpose(1, 0, 2).reshape(N * nu, -1)
        # Condensed cost 0.5 v'Hv + (F e0 + G d)'v; also the unconstrained law for all forms.
        H = SuQ @ self.Su
        H4 = H.reshape(N, nu, N, nu)
        t = np.arange(N)
        H4[t, :, t, :] += R  # + blockdiag(R, .., R)
        H *= 2.0
        H += H.T
        H *= 0.5
        self.Hc = H
        self.F, self.G = 2.0 * SuQ @ self.Sx, 2.0 * SuQ @ self.Sd
        cho = scipy.linalg.cho_factor(self.Hc)
        self.Kc, self.Kd = scipy.linalg.cho_solve(cho, self.F), scipy.linalg.cho_solve(cho, self.G)

        self.has_state = x_min is not None or x_max is not None
        self.form = "sparse" if self.has_state else "condensed"
        if self.has_state:
            x_min = np.full(nx, -_INF) if x_min is None else x_min
            x_max = np.full(nx, _INF) if x_max is None else x_max
            self.idx = np.flatnonzero(np.isfinite(x_min) | np.isfinite(x_max))
            self.x_min, self.x_max = x_min[self.idx], x_max[self.idx]
        else:
            self.idx = np.zeros(0, dtype=int)
        nb = len(self.idx)
        self.soft = bool(soft) and nb > 0
        self.n_slack = N * nb if self.soft else 0
        self._D = self._rate_matrix() if du_max is not None else None
        if self.form == "condensed":
            self.H, self.A_con, self.n = self.Hc, self._D, N * nu
        else:
            self._build_sparse(Q, R, P, slack_weight)
        self.m = 0 if self.A_con is None else self.A_con.shape[0]

    # ---- construction ------------------------------------------------------------------
    def _rate_matrix(self):
        """Rows of v_0 and v_t - v_{t-1}, (N*nu, N*nu)."""
        N, nu = self.N, self.nu
        return sp.eye(N * nu, format="csc") - sp.eye(N * nu, k=-nu, format="csc")

    def _build_sparse(self, Q, R, P, w1):
        N, nx, nu, nb = self.N, self.nx, self.nu, len(self.idx)
        ns = self.n_slack
        self.n = N * nx + N * nu + ns
        cost = [sp.kron(sp.eye(N - 1), Q), sp.csc_matrix(P), sp.kron(sp.eye(N), R)]
        if ns:
            cost.append(sp.eye(ns))
        self.H = 2.0 * sp.block_diag(cost, format="csc")
        self.q_const = np.concatenate([np.zeros(N * (nx + nu)), np.full(ns, float(w1))])
        # dynamics: e_{t+1} - A e_t - B v_t = d (t = 0: the right side is A e_0 + d)
        dyn = sp.hstack([sp.eye(N * nx) - sp.kron(sp.eye(N, k=-1), self.A),
                         -sp.kron(sp.eye(N), self.B), sp.csc_matrix((N * nx, ns))])
        sel = sp.kron(sp.eye(N), sp.eye(nx, format="csr")[self.idx])
        zeros_u = sp.csc_matrix((N * nb, N * nu))
        if self.soft:  # x_min - s <= x <= x_max + s as two one-sided row blocks
            state = [sp.hstack([sel, zeros_u, sp.eye(ns)]), sp.hstack([sel, zeros_u, -sp.eye(ns)])]
        else:
            state = [sp.hstack([sel, zeros_u])]
        blocks = [dyn] + state
        if self._D is not None:
            blocks.append(sp.hstack([sp.csc_matrix((N * nu, N * nx)), self._D,
                                     sp.csc_matrix((N * nu, ns))]))
        self.A_con = sp.vstack(blocks, format="csc")
        self._n_dyn, self._n_state = N * nx, sum(b.shape[0] for b in state)

    # ---- vectors -----------------------------------------------------------------------
    def set_reference(self, x_ref, u_ss, d):
        """Vectors fixed by the reference: input box, state bound offsets, the offset term."""
        N = self.N
        self.x_ref, self.u_ss, self.d = x_ref, u_ss, d
        self.kd = self.Kd @ d
        self.Sd_d = self.Sd @ d
        box_lo, box_hi = np.tile(self.u_min - u_ss, N), np.tile(self.u_max - u_ss, N)
        if self.form == "condensed":
            self.gd = self.G @ d
            self.lb, self.ub = box_lo, box_hi
            self.l, self.u = (None, None) if self._D is None else self._rate_bounds()
            return
        nxN = N * self.nx
        self.lb = np.concatenate([np.full(nxN, -_INF), box_lo, np.zeros(self.n_slack)])
        self.ub = np.concatenate([np.full(nxN, _INF), box_hi, np.full(self.n_slack, _INF)])
        lo = np.tile(self.x_min - x_ref[self.idx], N)
        hi = np.tile(self.x_max - x_ref[self.idx], N)
        dyn = np.tile(d, N)
        if self.soft:
            state_l = np.concatenate([lo, np.full_like(hi, -_INF)])
            state_u = np.concatenate([np.full_like(lo, _INF), hi])
        else:
            state_l, state_u = lo, hi
        self.l = np.concatenate([dyn, state_l])
        self.u = np.concatenate([dyn, state_u])
        if self._D is not None:
            rl, ru = self._rate_bounds()
            self.l, self.u = np.concatenate([self.l, rl]), np.concatenate([self.u, ru])
        self.q = self.q_const

    def _rate_bounds(self):
        """Bounds of all rate rows. The first block is set by every step; until then a finite
        placeholder, since back ends fix which bounds are finite at setup."""
        du = np.tile(self.du_max, self.N)
        lo, hi = -du, du.copy()
        lo[: self.nu], hi[: self.nu] = -1e6, 1e6
        return lo, hi

    def step_vectors(self, e0, v_prev=None, rate0=None):
        """The vectors that change with the state; returns a dict for ``backend.update``.

        Parameters
        ----------
        e0 : ndarray, (nx,)
            x - x_ref.
        v_prev, rate0 : ndarray, (nu,), optional
            With a rate limit: |v_0 - v_prev| <= rate0 (previous input minus u_ss, and
            ``du_max`` or a bound that leaves v_0 free inside the input box).
        """
        out = {}
        if self.form == "condensed":
            out["q"] = self.F @ e0 + self.gd
        else:
            self.l[: self.nx] = self.A @ e0 + self.d
            self.u[: self.nx] = self.l[: self.nx]
            out["l"], out["u"] = self.l, self.u
        if self._D is not None and v_prev is not None:
            k = self.m - self.N * self.nu
            self.l[k:k + self.nu], self.u[k:k + self.nu] = v_prev - rate0, v_prev + rate0
            out["l"], out["u"] = self.l, self.u
        return out

    def initial_vectors(self, e0):
        """Everything ``backend.setup`` needs besides the matrices, at state ``e0``."""
        q = self.F @ e0 + self.gd if self.form == "condensed" else self.q
        if self.form == "sparse":
            self.step_vectors(e0)
        return dict(q=q, l=self.l, u=self.u, lb=self.lb, ub=self.ub)

    # ---- solutions ---------------------------------------------------------------------
    def unconstrained(self, e0):
        """The unconstrained optimum v* (N*nu,) and whether it satisfies every constraint."""
        v = -(self.Kc @ e0) - self.kd
        lo, hi = (self.lb, self.ub) if self.form == "condensed" else (
            self.lb[self.N * self.nx:self.N * (self.nx + self.nu)],
            self.ub[self.N * self.nx:self.N * (self.nx + self.nu)])
        ok = bool(np.all(v >= lo) and np.all(v <= hi))
        if ok and self._D is not None:
            k = self.m - self.N * self.nu
            dv = self._D @ v
            ok = bool(np.all(dv >= self.l[k:]) and np.all(dv <= self.u[k:]))
        if ok and self.has_state:
            E = (self.Sx @ e0 + self.Su @ v + self.Sd_d).reshape(self.N, self.nx)[:, self.idx]
            ok = bool(np.all(E >= self.x_min - self.x_ref[self.idx])
                      and np.all(E <= self.x_max - self.x_ref[self.idx]))
        return v, ok

    def split(self, z, e0):
        """Inputs v (N, nu), states e (N+1, nx) incl. e_0, slacks (N, nb) from a solution."""
        N, nx, nu = self.N, self.nx, self.nu
        if self.form == "condensed" or len(z) == N * nu:
            v = z[: N * nu]
            E = self.Sx @ e0 + self.Su @ v + self.Sd_d
            s = np.zeros((N, 0))
        else:
            E, v = z[: N * nx], z[N * nx:N * (nx + nu)]
            s = z[N * (nx + nu):].reshape(N, -1)
        return v.reshape(N, nu), np.vstack([e0, E.reshape(N, nx)]), s

    def shifted(self, z):
        """The previous solution moved one step ahead (the last step repeated), for warm start."""
        N, nx, nu = self.N, self.nx, self.nu
        out = np.empty_like(z)
        if self.form == "condensed":
            out[:-nu], out[-nu:] = z[nu:], z[-nu:]
            return out
        E, V, S = z[: N * nx], z[N * nx:N * (nx + nu)], z[N * (nx + nu):]
        out[: N * nx - nx] = E[nx:]
        out[N * nx - nx:N * nx] = self.A @ E[-nx:] + self.B @ V[-nu:] + self.d
        out[N * nx:N * (nx + nu) - nu], out[N * (nx + nu) - nu:N * (nx + nu)] = V[nu:], V[-nu:]
        ns = len(S)
        if ns:
            nb = ns // N
            out[N * (nx + nu):N * (nx + nu) + ns - nb], out[-nb:] = S[nb:], 0.0
        return out
