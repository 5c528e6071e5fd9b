"""``"rowqp"``: the MPC's QP with soft state rows, by a Riccati interior point and an exact
active-set polish (numba), on DAQP's workspace.

The generic problem (:mod:`solvers.base`: rows, simple bounds, DAQP's soft rows) is DAQP's:
``setup``, ``update`` and ``solve`` without a stage structure are :class:`DAQPBackend`'s.
What this back end adds is the condensed MPC QP with soft state rows, given its stage
structure (:meth:`RowQPBackend.set_stages`, :meth:`RowQPBackend.set_stage_bounds`,
:meth:`RowQPBackend.set_initial`)::

    minimise    sum_{t=1}^{N-1} e_t' Q e_t + e_N' P e_N + sum_t v_t' R v_t
                + sum_{t,j} (w s_tj + s_tj^2)
    subject to  e_{t+1} = A e_t + B v_t + d,  e_0 given,
                v_lo <= v_t <= v_hi,  lo_j - s_tj <= e_tj <= hi_j + s_tj,  s >= 0

whose condensed form (the inputs v; the bounded states' rows A_con v, soft, of weights w and
1) is the problem set up. Why not an active-set method alone: the soft rows make it an exact
penalty problem whose optimum outside the box holds many constraints at once (input bounds,
rows at a bound, rows beyond one); a dual active-set method (DAQP) adds them one by one from
an empty working set, and a primal-dual active-set method swings and cycles on it (the
condensed Hessian is far from an M-matrix). An interior point takes a number of iterations
that hardly depends on the active set, and with the stage structure each costs one Riccati
recursion, O(N (nx^3 + nx^2 nu)), not the dense normal equations of the condensed QP
(docs/performance.md has the figures).

A solve (:meth:`RowQPBackend.solve` with the stage structure given):

1. warm (the caller's last plan is a start: ``set_initial(e0, warm=True)``): DAQP from its
   own working set, capped at ``warm_iterations`` (default :data:`WARM_ITERATIONS`);
2. else, or when DAQP reaches the cap: the interior point (Mehrotra's predictor-corrector
   from a strictly feasible start, the slacks eliminated stage by stage) to a duality
   measure ``ipm_first_tol``; its active set (a slack below its multiplier) goes to the
   polish: the exact minimiser on that set (one Cholesky of the free inputs' reduced
   Hessian, one of the held rows' Schur complement), taken only when it meets the KKT
   conditions (every bound and row on its side within ``tol``, every multiplier of its
   sign, a soft row's within [0, w] at its bound); a set they contradict is corrected and
   solved again, up to ``polish_iterations`` passes; a set still not verified: the interior
   point goes on from where it stopped to ``ipm_tol`` and the polish tries its set. The
   interior point, the identification and the polish are one compiled call
   (:func:`_stage_solve`);
3. when neither gives a verified answer: DAQP uncapped from its working set, its status as
   it is.

So an answer is a verified KKT point (exact, not the interior point's approximation) or
DAQP's, and ``iterations`` counts DAQP's, the interior point's and the polish's together.
"""

from __future__ import annotations

import functools
import numbers

import numpy as np
from numba import njit

from solvers.base import INF, MAX_ITER_LIMIT, refused
from solvers.boxqp_backend import _bwd, _chol, _fwd
from solvers.daqp_backend import DAQPBackend
from solvers.daqp_backend import _setting_names as _daqp_setting_names
from solvers.errors import SolverUsageError

# (numba caches a kernel by its own file: an edit to boxqp's _chol, _fwd or _bwd leaves
# rowqp's compiled callers stale in solvers/__pycache__ until that cache is cleared)

# DAQP's sense flags (its constants.h); slack-fixed: a soft row held at its bound, its
# slack 0 and its multiplier within [0, w] (clear: beyond the bound, the slack free)
_DAQP_ACTIVE, _DAQP_LOWER, _DAQP_SLACK_FIXED = 1, 2, 32

__all__ = ["RowQPBackend", "WARM_ITERATIONS", "IPM_TOL", "kkt_residual", "polish"]

#: DAQP's iterations from its last working set (a warm solve) before the interior point
#: takes over (a lower cap costs more than it saves: each interior-point answer makes the
#: next warm solve start from a set DAQP did not build, which costs it a factorisation).
WARM_ITERATIONS = 300
#: The interior point's duality measure at which its active set goes to the polish.
IPM_TOL = 1e-8
#: The looser measure at which it tries the polish first: a set the polish verifies there
#: saves the interior point's last iterations, one it does not costs a pass or three
#: (the interior point then goes on to IPM_TOL, and the polish tries again).
IPM_FIRST_TOL = 1e-4
#: The interior point's iteration cap and the polish's.
IPM_ITERATIONS, POLISH_ITERATIONS = 40, 3
#: The interior point's start: multipliers mu0 / slack with mu0 this times the soft rows'
#: weight (their multipliers at the optimum are of that order).
_MU0_PER_WEIGHT = 1.0
_DEFAULTS = {"warm_iterations": WARM_ITERATIONS, "ipm_tol": IPM_TOL,
             "ipm_first_tol": IPM_FIRST_TOL, "ipm_iterations": IPM_ITERATIONS,
             "polish_iterations": POLISH_ITERATIONS}
#: The polish's floating-point licence: sums reassociated (vectorised), never an assumption
#: that a value is finite (a hard row's weight is inf).
_REASSOC = {"reassoc", "contract", "nsz", "arcp"}
# status codes of the kernels
_OK, _SINGULAR, _NOT_CONVERGED = 1, -2, -4
#: How far a held row's value may be from its bound, in units of the primal tolerance: the
#: solve on a set meets it to rounding (about 1e-9 relative on an ill-conditioned set), an
#: inexact one misses it by far more (2e-4)
_HELD_SLACK = 100.0


# ---- the Riccati interior point ---------------------------------------------------------
@njit(cache=True, fastmath=True)
def _slacks(v, e, s, t, vlo, vhi, slo, shi, idx, tt, nu, nb):
    """The inequality slacks of stage ``tt`` (layout: :func:`_ipm`)."""
    for i in range(nu):
        t[tt, i] = v[tt, i] - vlo[tt, i]
        t[tt, nu + i] = vhi[tt, i] - v[tt, i]
    for k in range(nb):
        x = e[tt + 1, idx[k]]
        t[tt, 2 * nu + k] = x - slo[tt, k] + s[tt, k]
        t[tt, 2 * nu + nb + k] = shi[tt, k] - x + s[tt, k]
        t[tt, 2 * nu + 2 * nb + k] = s[tt, k]


@njit(cache=True, fastmath=True)
def _factor(A, B, Q2, P2, R2, dq, dr, Ps, Ls, Ss, W, N, nx, nu):
    """The Riccati recursion's matrices for the stage Hessians Q2 (stages 1..N-1), P2 (stage
    N), R2 plus the barrier's diagonals dq (N + 1, nx) and dr (N, nu): Ps[t] (nx, nx) the
    cost-to-go's Hessian, Ls[t] the Cholesky factor of R~_t + B' P_{t+1} B (nu, nu), Ss[t] =
    B' P_{t+1} A (nu, nx); W (nu + nx, nx) scratch. False when a factor is not positive
    definite."""
    for i in range(nx):
        for j in range(nx):
            Ps[N, i, j] = P2[i, j]
        Ps[N, i, i] += dq[N, i]
    for tt in range(N - 1, -1, -1):
        for a in range(nu):  # W[:nu] = B' P
            for j in range(nx):
                acc = 0.0
                for k in range(nx):
                    acc += B[k, a] * Ps[tt + 1, k, j]
                W[a, j] = acc
        for a in range(nu):
            for b in range(a + 1):
                acc = R2[a, b]
                for k in range(nx):
                    acc += W[a, k] * B[k, b]
                Ls[tt, a, b] = acc
            Ls[tt, a, a] += dr[tt, a]
            for j in range(nx):
                acc = 0.0
                for k in range(nx):
                    acc += W[a, k] * A[k, j]
                Ss[tt, a, j] = acc
        for j in range(nu):  # Cholesky, in place
            acc = Ls[tt, j, j]
            for c in range(j):
                acc -= Ls[tt, j, c] * Ls[tt, j, c]
            if not acc > 0.0:
                return False
            dd = np.sqrt(acc)
            Ls[tt, j, j] = dd
            for r in range(j + 1, nu):
                acc = Ls[tt, r, j]
                for c in range(j):
                    acc -= Ls[tt, r, c] * Ls[tt, j, c]
                Ls[tt, r, j] = acc / dd
        if tt == 0:
            break
        for j in range(nx):  # W[:nu] = L^-1 S
            for a in range(nu):
                acc = Ss[tt, a, j]
                for c in range(a):
                    acc -= Ls[tt, a, c] * W[c, j]
                W[a, j] = acc / Ls[tt, a, a]
        for i in range(nx):  # W[nu:] = P A
            for j in range(nx):
                acc = 0.0
                for k in range(nx):
                    acc += Ps[tt + 1, i, k] * A[k, j]
                W[nu + i, j] = acc
        for i in range(nx):  # P_t = Q~_t + A' P A - S' Re^-1 S (lower triangle, mirrored)
            for j in range(i + 1):
                acc = Q2[i, j]
                for k in range(nx):
                    acc += A[k, i] * W[nu + k, j]
                for a in range(nu):
                    acc -= W[a, i] * W[a, j]
                Ps[tt, i, j] = acc
                Ps[tt, j, i] = acc
            Ps[tt, i, i] += dq[tt, i]
    return True


@njit(cache=True, fastmath=True)
def _direction(A, B, Q2, P2, R2, idx, w, rho, v, e, s, y, t, tinv, pres, cc, Ps, Ls, Ss, Hs,
               Cx, lv, le, ls, kv, pv, tmp, dv, de, ds, dy, dt, N, nx, nu, nb, nk):
    """The Newton direction (dv, de, ds, dt, dy) for the centring terms ``cc`` (sigma mu -
    the corrector's products; 0: the predictor) on the factorised system; returns the step
    to the boundary of t > 0, y > 0 (at most 1)."""
    for tt in range(N):  # linear terms: grad J - sum_k a_k cc_k / t_k
        for i in range(nu):
            acc = 0.0
            for j in range(nu):
                acc += R2[i, j] * v[tt, j]
            lv[tt, i] = acc - cc[tt, i] * tinv[tt, i] + cc[tt, nu + i] * tinv[tt, nu + i]
    for tt in range(1, N + 1):
        Wt = P2 if tt == N else Q2
        for i in range(nx):
            acc = 0.0
            for j in range(nx):
                acc += Wt[i, j] * e[tt, j]
            le[tt, i] = acc
        for k in range(nb):
            c1 = cc[tt - 1, 2 * nu + k] * tinv[tt - 1, 2 * nu + k]
            c2 = cc[tt - 1, 2 * nu + nb + k] * tinv[tt - 1, 2 * nu + nb + k]
            c3 = cc[tt - 1, 2 * nu + 2 * nb + k] * tinv[tt - 1, 2 * nu + 2 * nb + k]
            lsk = w + 2.0 * rho * s[tt - 1, k] - (c1 + c2 + c3)
            ls[tt - 1, k] = lsk
            le[tt, idx[k]] += c2 - c1 - Cx[tt - 1, k] * lsk * Hs[tt - 1, k]
    for i in range(nx):
        pv[N, i] = le[N, i]
    for tt in range(N - 1, -1, -1):  # the backward pass of the vectors
        for a in range(nu):
            acc = lv[tt, a]
            for k in range(nx):
                acc += B[k, a] * pv[tt + 1, k]
            kv[tt, a] = acc
        for a in range(nu):
            acc = kv[tt, a]
            for c in range(a):
                acc -= Ls[tt, a, c] * kv[tt, c]
            kv[tt, a] = acc / Ls[tt, a, a]
        for a in range(nu - 1, -1, -1):
            acc = kv[tt, a]
            for r in range(a + 1, nu):
                acc -= Ls[tt, r, a] * kv[tt, r]
            kv[tt, a] = acc / Ls[tt, a, a]
        for a in range(nu):
            kv[tt, a] = -kv[tt, a]
        if tt == 0:
            break
        for i in range(nx):
            acc = le[tt, i]
            for k in range(nx):
                acc += A[k, i] * pv[tt + 1, k]
            for a in range(nu):
                acc += Ss[tt, a, i] * kv[tt, a]
            pv[tt, i] = acc
    for i in range(nx):
        de[0, i] = 0.0
    for tt in range(N):  # forward: dv = k - Re^-1 S de, de' = A de + B dv
        for a in range(nu):
            acc = 0.0
            for k in range(nx):
                acc += Ss[tt, a, k] * de[tt, k]
            tmp[a] = acc
        for a in range(nu):
            acc = tmp[a]
            for c in range(a):
                acc -= Ls[tt, a, c] * tmp[c]
            tmp[a] = acc / Ls[tt, a, a]
        for a in range(nu - 1, -1, -1):
            acc = tmp[a]
            for r in range(a + 1, nu):
                acc -= Ls[tt, r, a] * tmp[r]
            tmp[a] = acc / Ls[tt, a, a]
        for a in range(nu):
            dv[tt, a] = kv[tt, a] - tmp[a]
        for i in range(nx):
            acc = 0.0
            for k in range(nx):
                acc += A[i, k] * de[tt, k]
            for a in range(nu):
                acc += B[i, a] * dv[tt, a]
            de[tt + 1, i] = acc
    # the largest of 1, -dt/t and -dy/y (the step to the boundary is its inverse), divided
    # only where it grows; an absent inequality (tinv = y = dy = 0, t huge) never does
    worst = 1.0
    for tt in range(N):
        for k in range(nb):
            ds[tt, k] = -(ls[tt, k] + Cx[tt, k] * de[tt + 1, idx[k]]) * Hs[tt, k]
        for i in range(nu):
            dt[tt, i] = dv[tt, i]
            dt[tt, nu + i] = -dv[tt, i]
        for k in range(nb):
            x = de[tt + 1, idx[k]]
            dt[tt, 2 * nu + k] = x + ds[tt, k]
            dt[tt, 2 * nu + nb + k] = ds[tt, k] - x
            dt[tt, 2 * nu + 2 * nb + k] = ds[tt, k]
        for k in range(nk):
            yk, dtk = y[tt, k], dt[tt, k]
            dyk = pres[tt, k] * ((cc[tt, k] - yk * dtk) * tinv[tt, k] - yk)
            dy[tt, k] = dyk
            if -dtk > worst * t[tt, k]:
                worst = -dtk / t[tt, k]
            if -dyk > worst * yk:
                worst = -dyk / yk
    return 1.0 / worst


@njit(cache=True, fastmath=True)
def _ipm(A, B, Q2, P2, R2, idx, w, rho, e0, d, vlo, vhi, slo, shi, pres, v, e, s, y, t,
         tinv, F3, F2, tol, max_iter, mu0, fresh):
    """Mehrotra's predictor-corrector on the stage problem (module docstring), from a
    strictly feasible start (``fresh``) or on from where the last call left v, e, s, y, t
    (a tighter ``tol``); (status code, iterations), the answer in v (N, nu), e (N + 1, nx),
    s (N, nb), the inequalities' slacks t and multipliers y (N, nk) in the layout per stage
    [v - v_lo (nu), v_hi - v (nu), e_j - lo_j + s_j (nb), hi_j - e_j + s_j (nb), s_j
    (nb)], ``pres`` (N, nk) 1 where the inequality is there (a finite bound). F3, F2: the
    workspaces (:func:`stage_workspace`)."""
    N, nu = v.shape
    nx, nb = A.shape[0], idx.shape[0]
    nk = 2 * nu + 3 * nb
    Ps, Ls, Ss = F3[0], F3[1], F3[2]
    lv, le, ls, Hs, Cx, kv, pv, cc, dv, de, ds, dy, dt, W, dq, dr = (
        F2[0], F2[1], F2[2], F2[3], F2[4], F2[5], F2[6], F2[7], F2[8], F2[9], F2[10], F2[11],
        F2[12], F2[13], F2[14], F2[15])
    tmp = W[nu + nx]
    count = 0.0  # (an absent inequality: a bound at +-INF, its tinv and y 0 throughout)
    for tt in range(N):
        for k in range(nk):
            count += pres[tt, k]
    if fresh:
        for i in range(nx):
            e[0, i] = e0[i]
        for tt in range(N):  # inputs mid-box (or a unit inside an open side), states simulated
            for i in range(nu):
                lo, hi = vlo[tt, i], vhi[tt, i]
                if lo > -INF and hi < INF:
                    v[tt, i] = 0.5 * (lo + hi)
                elif lo > -INF:
                    v[tt, i] = lo + 1.0
                elif hi < INF:
                    v[tt, i] = hi - 1.0
                else:
                    v[tt, i] = 0.0
            for i in range(nx):
                acc = d[i]
                for k in range(nx):
                    acc += A[i, k] * e[tt, k]
                for k in range(nu):
                    acc += B[i, k] * v[tt, k]
                e[tt + 1, i] = acc
            for k in range(nb):  # slacks one beyond the violation
                x = e[tt + 1, idx[k]]
                viol = 0.0
                if slo[tt, k] > -INF:
                    viol = max(viol, slo[tt, k] - x)
                if shi[tt, k] < INF:
                    viol = max(viol, x - shi[tt, k])
                s[tt, k] = viol + 1.0
        for tt in range(N):
            _slacks(v, e, s, t, vlo, vhi, slo, shi, idx, tt, nu, nb)
            for k in range(nk):
                tinv[tt, k] = pres[tt, k] / t[tt, k]
                y[tt, k] = mu0 * tinv[tt, k]
        for i in range(nx):
            dq[0, i] = 0.0
    mu = 0.0
    for tt in range(N):
        for k in range(nk):
            mu += t[tt, k] * y[tt, k]
    it = 0
    while it < max_iter:
        it += 1
        mu /= count
        for tt in range(N):  # the barrier's diagonals, the slacks eliminated
            for i in range(nu):
                dr[tt, i] = y[tt, i] * tinv[tt, i] + y[tt, nu + i] * tinv[tt, nu + i]
            for i in range(nx):
                dq[tt + 1, i] = 0.0
            for k in range(nb):  # e_j's barrier term, its cross term with the slack
                d1 = y[tt, 2 * nu + k] * tinv[tt, 2 * nu + k]
                d2 = y[tt, 2 * nu + nb + k] * tinv[tt, 2 * nu + nb + k]
                d3 = y[tt, 2 * nu + 2 * nb + k] * tinv[tt, 2 * nu + 2 * nb + k]
                hsinv = 1.0 / (2.0 * rho + d1 + d2 + d3)
                Hs[tt, k], Cx[tt, k] = hsinv, d1 - d2
                dq[tt + 1, idx[k]] += d1 + d2 - (d1 - d2) * (d1 - d2) * hsinv
            for k in range(nk):
                cc[tt, k] = 0.0
        if not _factor(A, B, Q2, P2, R2, dq, dr, Ps, Ls, Ss, W, N, nx, nu):
            return _SINGULAR, it
        alpha = _direction(A, B, Q2, P2, R2, idx, w, rho, v, e, s, y, t, tinv, pres, cc, Ps,
                           Ls, Ss, Hs, Cx, lv, le, ls, kv, pv, tmp, dv, de, ds, dy, dt, N, nx,
                           nu, nb, nk)
        mu_aff = 0.0
        for tt in range(N):
            for k in range(nk):
                mu_aff += (t[tt, k] + alpha * dt[tt, k]) * (y[tt, k] + alpha * dy[tt, k])
        sigma = (mu_aff / count / mu) ** 3
        for tt in range(N):
            for k in range(nk):
                cc[tt, k] = pres[tt, k] * (sigma * mu - dt[tt, k] * dy[tt, k])
        alpha = _direction(A, B, Q2, P2, R2, idx, w, rho, v, e, s, y, t, tinv, pres, cc, Ps,
                           Ls, Ss, Hs, Cx, lv, le, ls, kv, pv, tmp, dv, de, ds, dy, dt, N, nx,
                           nu, nb, nk)
        alpha = min(1.0, 0.999 * alpha)
        mu = 0.0
        for tt in range(N):
            for i in range(nu):
                v[tt, i] += alpha * dv[tt, i]
            for i in range(nx):
                e[tt + 1, i] += alpha * de[tt + 1, i]
            for k in range(nb):
                s[tt, k] += alpha * ds[tt, k]
            _slacks(v, e, s, t, vlo, vhi, slo, shi, idx, tt, nu, nb)
            for k in range(nk):
                y[tt, k] += alpha * dy[tt, k]
                tinv[tt, k] = pres[tt, k] / t[tt, k]
                mu += t[tt, k] * y[tt, k]
        if not np.isfinite(mu):
            return _SINGULAR, it
        if mu / count < tol and alpha > 0.5:
            return _OK, it
    return _NOT_CONVERGED, it


# ---- the polish: the exact minimiser on an active set, verified ---------------------------
@njit(cache=True, fastmath=_REASSOC)
def _polish(H, A, q, l, u, lb, ub, w, rho, bs, rs, v, lam, r, K, Z, S, I3, rhs, tmp, tol,
            dtol, max_iter):
    """The minimiser of 0.5 v'Hv + q'v + sum_i psi_i(A_i v) over lb <= v <= ub, psi_i the soft
    row's w_i dist + rho_i dist^2 to [l_i, u_i] (w_i = inf: a hard row), on the active set
    given: box ``bs`` (n,) (-1 at lb, +1 at ub, 0 free), rows ``rs`` (m,) (+-1 held at u/l,
    +-2 beyond u/l with the penalty, 0 inside). Each pass solves on the set and checks the
    KKT conditions; a set they contradict is corrected and solved again, up to
    ``max_iter`` passes; a held row dependent on the others is held with multiplier 0 and
    judged by its value. (status code, passes): _OK when the answer v (n,) (the rows'
    multipliers in lam (m,), their values in r) meets every condition: each value on its
    side within tol (a held row's at its bound within :data:`_HELD_SLACK` tol, else the
    solve was inexact and there is no verdict), each multiplier's sign within tol times the
    largest term of the gradient it balances (at most dtol), a held soft row's multiplier
    within its own weight's scale of it; _SINGULAR when the free inputs' reduced Hessian is
    not positive definite. ``I3`` (4, k) int scratch, k >= max(n, m)."""
    n, m = H.shape[0], A.shape[0]
    F, O, E, dropped = I3[0], I3[1], I3[2], I3[3]
    it = 0
    while it < max_iter:
        it += 1
        nf = 0
        for j in range(n):
            if bs[j] == 0:
                F[nf] = j
                nf += 1
            else:
                v[j] = lb[j] if bs[j] < 0 else ub[j]
        no, ne = 0, 0
        for i in range(m):
            if rs[i] == 2 or rs[i] == -2:
                O[no] = i
                no += 1
            elif rs[i] != 0:
                E[ne] = i
                ne += 1
            lam[i] = 0.0
            dropped[i] = 0
        for a in range(nf):  # the reduced Hessian and gradient on the free inputs
            fa = F[a]
            for b in range(a + 1):
                K[a, b] = H[fa, F[b]]
            acc = q[fa]
            for j in range(n):
                if bs[j] != 0:
                    acc += H[fa, j] * v[j]
            rhs[a] = -acc
        for k in range(no):  # the penalised rows: rank-one terms
            i = O[k]
            up = rs[i] > 0
            bi = u[i] if up else l[i]
            acc = 0.0
            for j in range(n):
                if bs[j] != 0:
                    acc += A[i, j] * v[j]
            coef = (w[i] if up else -w[i]) + 2.0 * rho[i] * (acc - bi)
            two = 2.0 * rho[i]
            for a in range(nf):
                tmp[a] = A[i, F[a]]
            for a in range(nf):
                ta = tmp[a]
                rhs[a] -= ta * coef
                ta *= two
                for b in range(a + 1):
                    K[a, b] += ta * tmp[b]
        if not _chol(K, nf):
            return _SINGULAR, it
        _fwd(K, nf, rhs)
        if ne:  # the held rows: Z = L^-1 A_EF', S = Z'Z
            for e in range(ne):
                i = E[e]
                bi = u[i] if rs[i] > 0 else l[i]
                acc = 0.0
                for j in range(n):
                    if bs[j] != 0:
                        acc += A[i, j] * v[j]
                for a in range(nf):
                    Z[e, a] = A[i, F[a]]
                _fwd(K, nf, Z[e])
                acc2 = 0.0
                for a in range(nf):
                    acc2 += Z[e, a] * rhs[a]
                tmp[e] = acc2 - (bi - acc)
            # S = Z Z' by a bordered Cholesky, row by row: a held row dependent on those
            # before it (its pivot below 1e-10 of its norm) is left out with multiplier 0
            na = 0
            for e in range(ne):
                d2 = 0.0
                for a in range(nf):
                    d2 += Z[e, a] * Z[e, a]
                piv = d2
                for k in range(na):
                    acc = 0.0
                    for a in range(nf):
                        acc += Z[e, a] * Z[k, a]
                    for c in range(k):
                        acc -= S[na, c] * S[k, c]
                    S[na, k] = acc / S[k, k]
                    piv -= S[na, k] * S[na, k]
                if d2 > 0.0 and piv > 1e-10 * d2:
                    S[na, na] = np.sqrt(piv)
                    if na != e:
                        for a in range(nf):
                            Z[na, a] = Z[e, a]
                        E[na], E[e] = E[e], E[na]
                        tmp[na], tmp[e] = tmp[e], tmp[na]
                    na += 1
            for e in range(na, ne):
                dropped[E[e]] = 1
            _fwd(S, na, tmp)
            _bwd(S, na, tmp)
            for e in range(na):
                lam[E[e]] = tmp[e]
                for a in range(nf):
                    rhs[a] -= Z[e, a] * tmp[e]
        _bwd(K, nf, rhs)
        for a in range(nf):
            v[F[a]] = rhs[a]
        for i in range(m):
            acc = 0.0
            for j in range(n):
                acc += A[i, j] * v[j]
            r[i] = acc
        for k in range(no):
            i = O[k]
            if rs[i] > 0:
                lam[i] = w[i] + 2.0 * rho[i] * (r[i] - u[i])
            else:
                lam[i] = -w[i] + 2.0 * rho[i] * (r[i] - l[i])
        # a multiplier's sign within tol of the largest term of the gradient it balances
        # (q, H v, the rows' multipliers), not of the weight: multipliers of 1e-4 beside a
        # weight of 1e6 are not noise
        vmax, scale = 0.0, 1.0
        for j in range(n):
            vmax = max(vmax, abs(v[j]))
        for j in range(n):
            scale = max(scale, abs(q[j]), abs(H[j, j]) * vmax)
        for i in range(m):
            if rs[i] != 0:
                scale = max(scale, abs(lam[i]))
        stol = min(dtol, tol * scale)
        changed = 0
        for j in range(n):  # the box: free inside, held with mu = -(Hv + q + A'lam)_j signed
            if bs[j] == 0:
                if v[j] > ub[j] + tol * (1.0 + abs(ub[j])):
                    bs[j] = 2
                    changed += 1
                elif v[j] < lb[j] - tol * (1.0 + abs(lb[j])):
                    bs[j] = -2
                    changed += 1
                continue
            g = q[j]
            for c in range(n):
                g += H[j, c] * v[c]
            for k in range(no):
                g += A[O[k], j] * lam[O[k]]
            for k in range(ne):
                g += A[E[k], j] * lam[E[k]]
            if lb[j] < ub[j] and ((bs[j] > 0 and g > stol) or (bs[j] < 0 and g < -stol)):
                bs[j] = 3
                changed += 1
        for j in range(n):
            if bs[j] == 2 or bs[j] == -2:
                bs[j] //= 2
            elif bs[j] == 3:
                bs[j] = 0
        for i in range(m):  # the rows
            st, ri, lo, hi = rs[i], r[i], l[i], u[i]
            out_hi = ri > hi + tol * (1.0 + abs(hi))
            out_lo = ri < lo - tol * (1.0 + abs(lo))
            new = st
            if st == 0:
                if out_hi:
                    new = 1
                elif out_lo:
                    new = -1
            elif dropped[i]:  # (held, but dependent: by its value)
                if not w[i] < INF and ((st > 0 and out_hi) or (st < 0 and out_lo)):
                    return _NOT_CONVERGED, it  # (a hard row the set cannot hold: no verdict)
                if out_hi:
                    new = 2 if w[i] < INF else 1
                elif out_lo:
                    new = -2 if w[i] < INF else -1
                elif (st > 0 and ri < hi - tol * (1.0 + abs(hi))) or (
                        st < 0 and ri > lo + tol * (1.0 + abs(lo))):
                    new = 0
            elif st == 1 or st == -1:
                bi = hi if st > 0 else lo
                if abs(ri - bi) > _HELD_SLACK * tol * (1.0 + abs(bi)):
                    return _NOT_CONVERGED, it  # (the solve on the set was not exact)
                li = lam[i] * st
                if li < -stol:
                    new = 0
                elif li > w[i] + min(dtol, tol * max(scale, w[i])):  # (its own weight's scale)
                    new = 2 * st
            elif st == 2:
                if ri < hi - tol * (1.0 + abs(hi)):
                    new = 1
            elif ri > lo + tol * (1.0 + abs(lo)):
                new = -1
            if new != st:
                rs[i] = new
                changed += 1
        if changed == 0:
            return _OK, it
    return _NOT_CONVERGED, it


def polish(P: np.ndarray, q: np.ndarray, A: np.ndarray, l: np.ndarray, u: np.ndarray,
           lb: np.ndarray, ub: np.ndarray, w: np.ndarray, rho: np.ndarray, box: np.ndarray,
           rows: np.ndarray, passes: int = POLISH_ITERATIONS, tol: float = 1e-9
           ) -> tuple[bool, np.ndarray, int]:
    """The polish (:func:`_polish`) from the active set ``box`` (n,) and ``rows`` (m,) (codes
    there) of the QP with soft rows ``w``, ``rho`` (m,) (w = inf: hard): (verified, x (n,),
    passes); ``verified`` False (x then not an answer) when the passes end without a KKT
    point or the set's reduced Hessian is singular. P (n, n) dense positive definite, A
    (m, n) dense."""
    P, A = np.ascontiguousarray(P, dtype=float), np.ascontiguousarray(A, dtype=float)
    n, m = P.shape[0], A.shape[0]
    k = max(m, n, 1)
    v, lam, r = np.zeros(n), np.zeros(m), np.zeros(m)
    bs, rs = np.array(box, dtype=np.int64), np.array(rows, dtype=np.int64)
    finite = np.isfinite(w)
    dtol = tol * max(1.0, float(np.abs(np.diag(P)).max(initial=0.0)),
                     float(w[finite].max(initial=0.0)))
    l, u, lb, ub, w, rho = (np.asarray(a, dtype=float) for a in (l, u, lb, ub, w, rho))
    code, done = _polish(P, A, np.asarray(q, dtype=float), l, u, lb, ub, w, rho, bs, rs, v,
                         lam, r, np.zeros((n, n)), np.zeros((max(m, 1), n)),
                         np.zeros((max(m, 1), max(m, 1))), np.zeros((4, k), dtype=np.int64),
                         np.zeros(k), np.zeros(k), tol, dtol, passes)
    return code == _OK and bool(np.isfinite(v).all()), v, int(done)


def kkt_residual(P: np.ndarray, q: np.ndarray, A: np.ndarray, l: np.ndarray, u: np.ndarray,
                 lb: np.ndarray, ub: np.ndarray, w: np.ndarray, rho: np.ndarray,
                 x: np.ndarray, at_tol: float = 1e-7) -> float:
    """The largest violation of the KKT conditions at ``x`` (n,) of the QP with soft rows
    (:func:`polish`'s problem; ``w`` (m,) inf for a hard row): the distance outside the box
    and outside the hard rows, and the smallest stationarity residual |P x + q + A' lam +
    mu| over the multipliers the active constraints allow (a soft row beyond its bound: its
    penalty's gradient; a row within ``at_tol`` of a bound: lam in [0, w] at u, [-w, 0] at
    l, in [-w, w] where l = u; a bound of the box: mu >= 0 at ub, <= 0 at lb), found by
    bounded least squares; 0 exactly at the optimum. For tests."""
    from scipy.optimize import lsq_linear

    r = A @ x
    above, below = r - u, l - r
    soft = np.isfinite(w)
    lam = np.zeros(len(r))
    over = soft & (above > at_tol * (1 + np.abs(u)))
    under = soft & (below > at_tol * (1 + np.abs(l)))
    lam[over] = (w + 2 * rho * above)[over]
    lam[under] = -(w + 2 * rho * below)[under]
    g = P @ x + q + A.T @ lam
    at_u = np.isfinite(u) & (np.abs(above) <= at_tol * (1 + np.abs(u))) & ~over
    at_l = np.isfinite(l) & (np.abs(below) <= at_tol * (1 + np.abs(l))) & ~under & ~at_u
    at_ub = x >= ub - at_tol * (1 + np.abs(ub))
    at_lb = (x <= lb + at_tol * (1 + np.abs(lb))) & ~at_ub
    cols, lo, hi = [], [], []
    cap = np.where(soft, w, np.inf)
    equal = l == u  # (at both bounds: a multiplier of either sign)
    for mask, sign in ((at_u, 1.0), (at_l, -1.0)):
        for i in np.flatnonzero(mask):
            cols.append(A[i])
            lo.append(-cap[i] if sign < 0 or equal[i] else 0.0)
            hi.append(cap[i] if sign > 0 or equal[i] else 0.0)
    for mask, sign in ((at_ub, 1.0), (at_lb, -1.0)):
        for j in np.flatnonzero(mask):
            cols.append(np.eye(len(x))[j])
            lo.append(0.0 if sign > 0 else -np.inf)
            hi.append(np.inf if sign > 0 else 0.0)
    if cols:
        fit = lsq_linear(np.array(cols).T, -g, bounds=(lo, hi), tol=1e-14, lsmr_tol="auto")
        stationarity = np.abs(g + np.array(cols).T @ fit.x).max()
    else:
        stationarity = np.abs(g).max(initial=0.0)
    box = np.maximum(lb - x, 0.0) + np.maximum(x - ub, 0.0)
    hard = ~soft
    rows = max(np.maximum(above, 0.0)[hard].max(initial=0.0),
               np.maximum(below, 0.0)[hard].max(initial=0.0))
    return float(max(box.max(initial=0.0), rows, stationarity))


def stage_workspace(N: int, nx: int, nu: int, nb: int) -> tuple[tuple, tuple]:
    """The interior point's workspaces (F3, F2) for a horizon N, nx states, nu inputs and nb
    bounded states (:func:`_ipm`)."""
    nk = 2 * nu + 3 * nb
    F3 = (np.zeros((N + 1, nx, nx)), np.zeros((N, nu, nu)), np.zeros((N, nu, nx)))
    F2 = (np.zeros((N, nu)), np.zeros((N + 1, nx)), np.zeros((N, nb)), np.zeros((N, nb)),
          np.zeros((N, nb)), np.zeros((N, nu)), np.zeros((N + 1, nx)), np.zeros((N, nk)),
          np.zeros((N, nu)), np.zeros((N + 1, nx)), np.zeros((N, nb)), np.zeros((N, nk)),
          np.zeros((N, nk)), np.zeros((nu + nx + 1, max(nx, nu))), np.zeros((N + 1, nx)),
          np.zeros((N, nu)))
    return F3, F2


@njit(cache=True)
def _identify(y, t, s, nu, nb, bs, rs):
    """The interior point's active set: a bound whose slack is below its multiplier is held,
    a soft row held beyond its bound when its slack variable exceeds its own multiplier;
    into ``bs`` (N nu,) and ``rs`` (N nb,) (the polish's codes)."""
    N = y.shape[0]
    for tt in range(N):
        for i in range(nu):
            j = tt * nu + i
            bs[j] = -1 if y[tt, i] > t[tt, i] else (1 if y[tt, nu + i] > t[tt, nu + i] else 0)
        for k in range(nb):
            i = tt * nb + k
            far = 2 if s[tt, k] > y[tt, 2 * nu + 2 * nb + k] else 1
            if y[tt, 2 * nu + k] > t[tt, 2 * nu + k]:
                rs[i] = -far
            elif y[tt, 2 * nu + nb + k] > t[tt, 2 * nu + nb + k]:
                rs[i] = far
            else:
                rs[i] = 0


@njit(cache=True)
def _stage_solve(A, B, Q2, P2, R2, idx, w, e0, d, vlo, vhi, slo, shi, pres, v, e, s, y, t,
                 tinv, F3, F2, first_tol, tol, max_iter, mu0, H, Ac, q, l, u, lb, ub, wr, rr,
                 bs, rs, x, lam, r, K, Z, S, I3, rhs, tmp, ptol, dtol, passes):
    """The interior point to the duality measure ``first_tol`` and the polish from its
    active set; when the polish does not verify it, the interior point on to ``tol`` and the
    polish again: one call, (status code, interior-point iterations, polish passes, the
    measure of the set the polish verified), the verified answer in x (n,) when _OK. The
    stage problem's arguments are :func:`_ipm`'s, the condensed QP's (H, Ac, q, l, u, lb, ub,
    wr, rr, ...) :func:`_polish`'s."""
    N, nu = v.shape
    nb = idx.shape[0]
    code, its = _ipm(A, B, Q2, P2, R2, idx, w, 1.0, e0, d, vlo, vhi, slo, shi, pres, v, e, s, y,
                     t, tinv, F3, F2, first_tol, max_iter, mu0, True)
    done = 0
    while code == _OK:
        _identify(y, t, s, nu, nb, bs, rs)
        pc, more = _polish(H, Ac, q, l, u, lb, ub, wr, rr, bs, rs, x, lam, r, K, Z, S, I3, rhs,
                           tmp, ptol, dtol, passes)
        done += more
        if pc == _OK:
            return _OK, its, done, first_tol
        if first_tol <= tol:
            break
        first_tol = tol  # (once: on to the final measure)
        code, more = _ipm(A, B, Q2, P2, R2, idx, w, 1.0, e0, d, vlo, vhi, slo, shi, pres, v, e,
                          s, y, t, tinv, F3, F2, tol, max_iter - its, mu0, False)
        its += more
    return (code if code != _OK else _NOT_CONVERGED), its, done, first_tol


@functools.cache
def _setting_names() -> frozenset[str]:
    """DAQP's settings and this back end's own."""
    return _daqp_setting_names() | frozenset(_DEFAULTS)


class RowQPBackend(DAQPBackend):
    """DAQP (:class:`~solvers.daqp_backend.DAQPBackend`: the generic problem, its settings and
    statuses) plus the MPC's stage path (module docstring): once the condensed MPC QP's stage
    structure is given (:meth:`set_stages`, :meth:`set_stage_bounds`) and each solve's
    initial state (:meth:`set_initial`), :meth:`solve` runs the warm DAQP, the interior point
    and its polish, DAQP uncapped last; ``last_path`` says which answered ("daqp", "ipm",
    "daqp-fallback"). Native settings besides DAQP's: ``warm_iterations`` (int >= 0: the
    warm DAQP's cap; 0: every solve from the interior point), ``ipm_first_tol`` (float in
    (0, 0.1]: the duality measure at which the interior point first hands its active set to
    the polish), ``ipm_tol`` (float in (0, 1e-3]: the one it goes on to when the polish
    does not verify that set), ``ipm_iterations`` (int >= 1: the interior point's cap),
    ``polish_iterations`` (int >= 1: the polish's passes per set). ``last_ipm_tol``: the
    measure of the set the polish verified at the last "ipm" answer. ``tol`` is DAQP's
    primal tolerance and the polish's (relative; default 1e-9 for the polish). On the stage
    path DAQP's workspace is brought up to date only when DAQP is called."""

    name = "rowqp"

    native_settings = staticmethod(_setting_names)

    def _check_values(self, native):
        ours = {k: v for k, v in native.items() if k in _DEFAULTS}
        super()._check_values({k: v for k, v in native.items() if k not in _DEFAULTS})
        for key, value in ours.items():
            integral = isinstance(value, numbers.Integral) and not isinstance(value, bool)
            if key in ("ipm_tol", "ipm_first_tol"):
                ok = (isinstance(value, numbers.Real) and not isinstance(value, bool)
                      and 0 < value <= (1e-3 if key == "ipm_tol" else 1e-1))
            else:
                low = 0 if key == "warm_iterations" else 1
                ok = integral and low <= value <= MAX_ITER_LIMIT
            if not ok:
                raise refused(self.name, key, value, _DEFAULTS[key])

    def _translated(self):
        return {k: v for k, v in super()._translated().items() if k not in _DEFAULTS}

    def _setup(self, P, q, A, l, u, lb, ub):
        self._stale = None  # (a stage solve defers DAQP's update: _update)
        super()._setup(P, q, A, l, u, lb, ub)
        n, m = self.n, self.m
        self._w, self._rho = np.full(m, np.inf), np.ones(m)  # the polish's rows
        self._hmax = float(np.abs(np.diag(self._P)).max(initial=0.0))
        if self._soft is not None:
            rows, linear, quadratic = self._soft
            self._w[rows], self._rho[rows] = linear, quadratic
        pol = getattr(self, "_pol", None)  # (a reset keeps the workspaces: warm in cache)
        if pol is None or pol["v"].shape != (n,) or pol["lam"].shape != (m,):
            self._polish_arrays()
        self._handover = False  # whether DAQP is to start from the polished set
        self._e0 = None
        self.last_path = self.last_ipm_tol = None
        if getattr(self, "_stages", None) is not None:
            self._stage_box()

    def _polish_arrays(self):
        """The polish's workspace, new."""
        n, m = self.n, self.m
        k = max(m, n, 1)
        self._pol = dict(v=np.zeros(n), lam=np.zeros(m), r=np.zeros(m), K=np.zeros((n, n)),
                         Z=np.zeros((max(m, 1), n)), S=np.zeros((max(m, 1), max(m, 1))),
                         I3=np.zeros((4, k), dtype=np.int64), rhs=np.zeros(k), tmp=np.zeros(k))
        self._work_bs, self._work_rs = np.zeros(n, dtype=np.int64), np.zeros(m, dtype=np.int64)

    def spawn(self) -> RowQPBackend:
        """As :meth:`QPBackend.spawn`, with workspaces of its own."""
        other = super().spawn()
        assert isinstance(other, RowQPBackend)
        other._polish_arrays()
        if getattr(other, "_stages", None) is not None:
            other._stage_arrays()
        return other

    def _update(self, q, l, u, lb, ub):
        if getattr(self, "_stages", None) is None:
            super()._update(q, l, u, lb, ub)
            return
        if q is not None:  # the polish reads q here, DAQP gets it when it is called
            self._q[:] = q
        stale = self._stale or (False, False)
        self._stale = (stale[0] or l is not None or u is not None,
                       stale[1] or lb is not None or ub is not None)

    def _sync(self):
        """Bring DAQP's workspace up to date with the vectors the stage path kept."""
        if self._stale is None:
            return
        rows, box = self._stale
        kept = self._kept
        self._stale = None
        super()._update(self._q, kept["l"] if rows or box else None,
                        kept["u"] if rows or box else None, kept["lb"] if box else None,
                        kept["ub"] if box else None)

    def warm_start(self, x: np.ndarray | None = None, y: np.ndarray | None = None) -> None:
        self._sync()
        super().warm_start(x, y)

    # ---- the stage structure ----------------------------------------------------------------
    def set_stages(self, A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
                   P: np.ndarray, N: int, bounded: np.ndarray) -> None:
        """The stage structure of the condensed MPC QP set up: the model e' = A e + B v + d
        (A (nx, nx), B (nx, nu)), the weights Q, R, the terminal P (the cost sum e'Qe +
        e_N'Pe_N + v'Rv), horizon N, the indices (nb,) of the bounded states; the soft
        rows' weights are those of setup (one linear weight, quadratic 1: the MPC's).

        Raises
        ------
        SolverUsageError
            Before setup, or a structure that is not the QP's (N nu variables, N nb soft
            rows of one weight and unit quadratic weight).
        """
        self._require_setup("set_stages")
        nx, nu = np.shape(B)
        bounded = np.asarray(bounded, dtype=np.int64)
        nb, w = len(bounded), self._w
        if (self.n != N * nu or self.m != N * nb or not nb or not np.isfinite(w).all()
                or np.ptp(w) != 0 or not (self._rho == 1.0).all()):
            raise SolverUsageError(f"{self.name}: set_stages takes the condensed MPC QP with "
                                   "soft state rows alone (N nu variables, N nb soft rows of "
                                   "one weight, unit quadratic weight)")
        self._stages = dict(A=np.ascontiguousarray(A, dtype=float),
                            B=np.ascontiguousarray(B, dtype=float),
                            Q2=2.0 * np.asarray(Q, dtype=float),
                            R2=2.0 * np.asarray(R, dtype=float),
                            P2=2.0 * np.asarray(P, dtype=float), idx=bounded, w=float(w[0]))
        self._shape = (N, nu, nb)
        self._stage_arrays()

    def _stage_arrays(self):
        """The interior point's arrays, new (a spawned back end has its own)."""
        (N, nu, nb), nx = self._shape, self._stages["A"].shape[0]
        nk = 2 * nu + 3 * nb
        self._ipm_arrays = dict(v=np.zeros((N, nu)), e=np.zeros((N + 1, nx)),
                                s=np.zeros((N, nb)), y=np.zeros((N, nk)), t=np.zeros((N, nk)),
                                tinv=np.zeros((N, nk)))
        self._F3, self._F2 = stage_workspace(N, nx, nu, nb)

    def set_stage_bounds(self, d: np.ndarray, x_lo: np.ndarray, x_hi: np.ndarray) -> None:
        """The reference's offset d (nx,) of the model and the bounds (nb,) of the bounded
        states' deviations e_j (the state box less the reference, +-inf where open); the
        inputs' box is the QP's (lb, ub). Forgets the last active set."""
        N, nu, nb = self._shape
        self._d = np.asarray(d, dtype=float).copy()
        self._slo, self._shi = np.empty((N, nb)), np.empty((N, nb))
        self._slo[:], self._shi[:] = np.maximum(x_lo, -INF), np.minimum(x_hi, INF)
        self._stage_box()

    def _stage_box(self):
        N, nu, nb = self._shape
        lb, ub = self._kept["lb"], self._kept["ub"]
        self._vlo, self._vhi = lb.reshape(N, nu).copy(), ub.reshape(N, nu).copy()
        pres = np.ones((N, 2 * nu + 3 * nb))
        pres[:, :nu] = self._vlo > -INF
        pres[:, nu:2 * nu] = self._vhi < INF
        pres[:, 2 * nu:2 * nu + nb] = self._slo > -INF
        pres[:, 2 * nu + nb:2 * nu + 2 * nb] = self._shi < INF
        self._pres = pres
        self._box_kept = (lb.copy(), ub.copy())

    def set_initial(self, e0: np.ndarray, warm: bool) -> None:
        """The next solve's initial deviation e_0 (nx,) and whether the caller's last plan is
        a start (False after a reference change, a fallback or a reset: the solve is cold)."""
        self._e0, self._warm_wanted = e0, warm

    def _solve(self):
        if getattr(self, "_stages", None) is None or self._e0 is None:
            self._sync()
            return super()._solve()
        lb, ub = self._kept["lb"], self._kept["ub"]
        if not (np.array_equal(lb, self._box_kept[0]) and np.array_equal(ub, self._box_kept[1])):
            self._stage_box()
        cap = self.native.get("warm_iterations", WARM_ITERATIONS)
        spent = 0
        if self._warm_wanted and cap:  # DAQP from its working set, capped
            self._sync()
            # (the interior point answered last: its active set, where DAQP can take it)
            handed = self._handover and self._hand_over()
            full = self._model.settings["iter_limit"]
            if cap < full:
                self._model.settings = {"iter_limit": cap}
            try:
                x, _, flag, info = self._model.solve()
            finally:
                if cap < full:
                    self._model.settings = {"iter_limit": full}
            self._cold, spent = False, info["iterations"]
            # DAQP from a working set it did not make: its answer checked by the polish, and
            # no verdict of it taken (the interior point answers instead)
            if handed:
                x, checked = self._checked(info["lam"]) if flag in (1, 2) else (None, 0)
                spent += checked
                flag = 1 if x is not None else -4
            if flag != -4 or (cap >= full and not handed):  # (an answer, or DAQP's verdict)
                self.last_path = "daqp"
                return x, flag, spent
        its, x = self._interior()
        spent += its
        if x is not None:
            self.last_path, self._handover = "ipm", True
            return x, 1, spent
        self._sync()  # DAQP, uncapped, from its working set
        x, flag, more = super()._solve()
        self.last_path = "daqp-fallback"
        return x, flag, spent + more

    def _hand_over(self) -> bool:
        """DAQP's working set: the last polished active set, its soft rows held at their
        bound marked slack-fixed and those beyond it slack-free (unmarked, DAQP took a held
        row for one beyond it and needed about a hundred iterations to find the set it was
        given). Handed when the constraints of zero slack (the input bounds and the held
        rows) are at most n (more would be dependent; a slack-free row adds a regularised
        pivot of its own, within DAQP's room for n plus the soft rows), and never beside
        equality rows: DAQP (0.11) activates those a second time after a handed constraint
        that comes before them, and the doubled rows gave wrong answers or wrote out of its
        memory. Whether it was handed."""
        n = self.n
        self._handover = False
        if self._fixed.any():
            return False
        bs, rs = self._work_bs, self._work_rs
        rows, held = rs != 0, np.abs(rs) == 1
        if np.count_nonzero(bs) + np.count_nonzero(held) > n:
            return False
        sense = self._sense.copy()
        sense[:n][bs != 0] |= _DAQP_ACTIVE
        sense[:n][bs < 0] |= _DAQP_LOWER
        sense[n:][rows] |= _DAQP_ACTIVE
        sense[n:][rows & (rs < 0)] |= _DAQP_LOWER
        sense[n:][held] |= _DAQP_SLACK_FIXED
        self._model.update(sense=sense)
        return True

    def _checked(self, lam):
        """The polish, one pass, from the active set of DAQP's multipliers ``lam`` (n + m,):
        (the verified answer or None, 1)."""
        n, w = self.n, self._w
        box, rows = lam[:n], lam[n:]
        self._work_bs[:] = np.sign(box)
        self._work_rs[:] = np.sign(rows) * np.where(np.abs(rows) > w, 2, 1) * (rows != 0)
        return self._polished(1)

    def _polished(self, passes):
        """The polish from the working arrays' active set: (the verified answer or None,
        passes)."""
        p, st = self._pol, self._stages
        tol = 1e-9 if self.tol is None else self.tol
        kept = self._kept
        dtol = tol * max(1.0, st["w"], self._hmax)  # (multipliers up to the weight)
        code, done = _polish(self._P, self._A, self._q, kept["l"], kept["u"], kept["lb"],
                             kept["ub"], self._w, self._rho, self._work_bs, self._work_rs,
                             p["v"], p["lam"], p["r"], p["K"], p["Z"], p["S"], p["I3"],
                             p["rhs"], p["tmp"], tol, dtol, passes)
        if code != _OK or not np.isfinite(p["v"]).all():
            return None, done
        return p["v"].copy(), done

    def _interior(self):
        """The interior point and the polish (:func:`_stage_solve`, one compiled call): (their
        iterations, the verified answer (n,) or None)."""
        st, a, p, kept = self._stages, self._ipm_arrays, self._pol, self._kept
        mu0 = _MU0_PER_WEIGHT * max(1.0, st["w"])
        tol = 1e-9 if self.tol is None else self.tol
        dtol = tol * max(1.0, st["w"], self._hmax)  # (multipliers up to the weight)
        final = self.native.get("ipm_tol", IPM_TOL)
        try:
            code, its, passes, measure = _stage_solve(
                st["A"], st["B"], st["Q2"], st["P2"], st["R2"], st["idx"], st["w"], self._e0,
                self._d, self._vlo, self._vhi, self._slo, self._shi, self._pres, a["v"],
                a["e"], a["s"], a["y"], a["t"], a["tinv"], self._F3, self._F2,
                max(final, self.native.get("ipm_first_tol", IPM_FIRST_TOL)), final,
                self.native.get("ipm_iterations", IPM_ITERATIONS), mu0, self._P, self._A,
                self._q, kept["l"], kept["u"], kept["lb"], kept["ub"], self._w, self._rho,
                self._work_bs, self._work_rs, p["v"], p["lam"], p["r"], p["K"], p["Z"], p["S"],
                p["I3"], p["rhs"], p["tmp"], tol, dtol,
                self.native.get("polish_iterations", POLISH_ITERATIONS))
        except ZeroDivisionError:  # (numba's division by an exact zero, a step onto the
            return 0, None         # boundary: not converged, DAQP answers instead)
        if code != _OK or not np.isfinite(p["v"]).all():
            return its + passes, None
        self.last_ipm_tol = measure
        return its + passes, p["v"].copy()
