"""The condensed QP (inputs only), and what the sparse one shares with it.

With e_t = x_t - x_ref, v_t = u_t - u_ss, d = A x_ref + B u_ss + c - x_ref the model is
e_{t+1} = A e_t + B v_t + d, the states E = Sx e_0 + Su v + Sd d, and the cost (up to a
constant) sum_{t=1}^{N-1} e_t' Q e_t + e_N' P e_N + sum_t v_t' R v_t = 0.5 v' Hc v +
(F e_0 + G d)' v, with the input box and the rate rows l <= D v <= u. Per step only ``q``
(and the first rate rows) change. When the unconstrained optimum v* = -(Kc e_0 + Kd d) meets
every constraint it is the solution, and the back end is not called (the shortcut).
"""

import copy

import numpy as np
import scipy.linalg
import scipy.sparse as sp

import solvers
from solvers import Status

from ..errors import NumericalError
from .formulation import Formulation

__all__ = ["CondensedQP", "prediction_matrices"]


def prediction_matrices(A, B, N):
    """Sx (N*nx, nx), Su (N*nx, N*nu), Sd (N*nx, nx) with E = Sx e_0 + Su v + Sd d the
    states e_1..e_N of e_{t+1} = A e_t + B v_t + d; A (nx, nx), B (nx, nu)."""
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


class CondensedQP(Formulation):
    """The condensed form of ``problem`` (an :class:`MPCProblem` without state bounds: the MPC
    refuses them) on ``backend`` (set up by the first :meth:`set_reference`), with the
    ``shortcut`` or without. Attributes: the QP's ``H``, ``A_con`` (None without rows), ``n``,
    ``m``, its vectors ``q``, ``l``, ``u``, ``lb``, ``ub``; the condensed cost and law ``Hc``
    (N*nu, N*nu), ``F``, ``G``, ``Kc``, ``Kd`` (N*nu, nx) as above."""

    name = "condensed"

    def __init__(self, problem, backend, shortcut=True):
        p, N = problem, problem.N
        self.idx = p.bounded
        self.problem, self.backend, self.shortcut = p, backend, bool(shortcut)
        nx, nu = p.B.shape
        self.nx, self.nu, self.N = nx, nu, N
        self.Sx, self.Su, self.Sd = prediction_matrices(p.A, p.B, N)
        # Su' blockdiag(Q, .., Q, P), block-column by block-column (never formed itself)
        weights = np.stack([p.Q] * (N - 1) + [p.P])  # (N, nx, nx)
        Su3 = self.Su.reshape(N, nx, N * nu)
        SuQ = np.matmul(Su3.transpose(0, 2, 1), weights).transpose(1, 0, 2).reshape(N * nu, -1)
        H = SuQ @ self.Su
        t = np.arange(N)
        H.reshape(N, nu, N, nu)[t, :, t, :] += p.R  # + blockdiag(R, .., R)
        self.Hc = H + H.T  # 2 (Su' Q Su + R), exactly symmetric
        self.F, self.G = 2.0 * SuQ @ self.Sx, 2.0 * SuQ @ self.Sd
        try:
            cho = scipy.linalg.cho_factor(self.Hc)
        except np.linalg.LinAlgError:
            raise NumericalError(
                "the condensed QP's Hessian is not positive definite in floating point: the "
                f"model's predictions over {N} steps grow to {np.abs(self.Su).max():.3g} (a "
                "model unstable over the horizon; more data, a ridge or a shorter horizon)"
            ) from None
        self.Kc, self.Kd = scipy.linalg.cho_solve(cho, self.F), scipy.linalg.cho_solve(cho, self.G)
        self.x_min, self.x_max = p.x_min[self.idx], p.x_max[self.idx]
        self.soft = p.soft and len(self.idx) > 0
        self.n_slack = N * len(self.idx) if self.soft else 0
        # rows of v_0 and v_t - v_{t-1}, (N*nu, N*nu)
        self._D = None if p.du_max is None else (sp.eye(N * nu, format="csc")
                                                  - sp.eye(N * nu, k=-nu, format="csc"))
        self._build()
        self.m = 0 if self.A_con is None else self.A_con.shape[0]
        self.z = self.e0 = None

    def _build(self):
        """Set ``H``, ``A_con``, ``n`` and ``_v``, the inputs' slice of z."""
        self.H, self.A_con, self.n = self.Hc, self._D, self.N * self.nu
        self._v = slice(0, self.n)

    def _reference_vectors(self, box_lo, box_hi):
        """``lb``, ``ub``, ``l``, ``u`` of the reference; ``box_*`` the bounds (N*nu,) of v."""
        self.gd = self.G @ self.d
        self.lb, self.ub = box_lo, box_hi
        self.l, self.u = (None, None) if self._D is None else self._rate_rows()

    def _rate_rows(self):
        """(lower, upper) (N*nu,) of the rate rows: +-du_max, the first block a finite
        placeholder until a step sets it (back ends fix which bounds are finite at setup)."""
        hi = np.tile(self.problem.du_max, self.N)
        hi[: self.nu] = 1e6
        return -hi, hi

    def _step_vectors(self, e0):
        """The vectors of state ``e0`` = x - x_ref for ``backend.update``, set in place."""
        self.q = self.F @ e0 + self.gd
        return {"q": self.q}

    def _inputs(self, z):
        """The inputs v (N*nu,) of a solution (the shortcut's solution is v itself)."""
        return z[self._v] if len(z) == self.n else z

    def _split(self, z):
        """States E (N*nx,) and slacks (N, nb) of a solution; here by the predictions."""
        E = self.Sx @ self.e0 + self.Su @ z + self.Sd_d
        return E, np.zeros((self.N, self.n_slack // self.N))  # feasible: no slack

    # ---- the protocol --------------------------------------------------------------------
    def set_reference(self, x_ref, u_ss):
        p, N = self.problem, self.N
        d = p.A @ x_ref + p.B @ u_ss + p.c - x_ref
        self.x_ref, self.u_ss, self.d = x_ref, u_ss, d
        self.kd, self.Sd_d = self.Kd @ d, self.Sd @ d
        self._reference_vectors(np.tile(p.u_min - u_ss, N), np.tile(p.u_max - u_ss, N))
        self.z = None
        self._step_vectors(np.zeros(self.nx))
        vectors = dict(q=self.q, l=self.l, u=self.u, lb=self.lb, ub=self.ub)
        if self.backend.n is None:
            self.backend.setup(self.H, A=self.A_con, **vectors)
        else:
            self.backend.update(**vectors)

    def update(self, x, u_prev=None, rate0=None):
        self.e0 = e0 = x - self.x_ref
        self._vectors = self._step_vectors(e0)
        if self._D is not None:  # the first rate rows: |v_0 - v_prev| <= rate0
            v_prev, k = u_prev - self.u_ss, self.m - self.N * self.nu
            self.l[k:k + self.nu], self.u[k:k + self.nu] = v_prev - rate0, v_prev + rate0
            self._vectors["l"], self._vectors["u"] = self.l, self.u

    def solve(self):
        if self.shortcut:
            v = -(self.Kc @ self.e0) - self.kd
            if self._feasible(v):
                self.z = v
                return Status.SOLVED, 0
        backend = self.backend
        try:
            backend.update(**self._vectors)
        except solvers.NonFiniteDataError:  # vectors that overflowed at a huge state
            self.z = None
            return Status.NON_FINITE, 0
        guess = self.shift() if backend.takes_primal_warm_start else None
        if guess is not None:
            backend.warm_start(x=guess)
        res = backend.solve()
        self.z = res.x if res.status.ok else None
        return res.status, res.iterations

    def first_input(self):
        return self.u_ss + self._inputs(self.z)[: self.nu]

    def plan(self):
        E, s = self._split(self.z)
        return (self.u_ss + self._inputs(self.z).reshape(self.N, self.nu),
                self.x_ref + np.vstack([self.e0, E.reshape(self.N, self.nx)]), s)

    def shift(self):
        return None if self.z is None else np.concatenate([self.z[self.nu :], self.z[-self.nu :]])

    def forget(self):
        self.z = None

    def reset(self):
        self.forget()
        self.backend.reset()

    def spawn(self):
        other = copy.copy(self)  # (set_reference builds new vectors)
        other.backend = self.backend.spawn()
        return other

    def _feasible(self, v):
        """Whether the inputs ``v`` (N*nu,) meet the input box, the rate rows and the state
        box from the state of the last :meth:`update`."""
        lo, hi = self.lb[self._v], self.ub[self._v]
        if not ((v >= lo).all() and (v <= hi).all()):
            return False
        if self._D is not None:
            k, dv = self.m - self.N * self.nu, self._D @ v
            if not ((dv >= self.l[k:]).all() and (dv <= self.u[k:]).all()):
                return False
        if len(self.idx):
            E = (self.Sx @ self.e0 + self.Su @ v + self.Sd_d).reshape(self.N, self.nx)
            E, ref = E[:, self.idx], self.x_ref[self.idx]
            return bool((E >= self.x_min - ref).all() and (E <= self.x_max - ref).all())
        return True
