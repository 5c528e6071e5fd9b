"""``"boxqp"``: a dedicated solver of the box-constrained QP, compiled with numba.

The problem is the base form without rows::

    minimise    0.5 z' P z + q' z
    subject to  lb <= z <= ub

with ``P`` fixed (positive definite) and ``q``, ``lb``, ``ub`` changing per solve: the input-box
MPC's condensed QP. ``setup`` factorises ``P`` once and keeps its inverse ``M``; the
unconstrained minimiser is then ``z_u = -M q``, one mat-vec. Given a working set W of bounds
held active (each at its lower or upper side), the minimiser on W is ``z = z_u + M[:, W] mu``
with ``M[W, W] mu = b_W - z_u[W]``, and the gradient ``P z + q`` is ``mu`` on W and zero
elsewhere, so the multipliers come free; with more bounds held than variables free, the
smaller system ``P[F, F] z_F = -(q_F + P[F, W] b_W)`` on the free set F is solved instead.
Either way one Cholesky of at most n/2 x n/2 per iteration.

A solve: if ``z_u`` is inside the box it is the answer (no iteration). Else a primal-dual
active-set method (Hintermueller, Ito and Kunisch 2002) from the working set of the last
solve: each iteration solves on W, then releases the bounds whose multiplier has the wrong
sign and adds the free variables outside the box; it stops when W is unchanged, which is the
KKT point. It may cycle on a Hessian that is not an M-matrix, so after ``pdas_iterations``
(default :data:`PDAS_ITERATIONS`) it hands over to a primal active-set method from the
iterate clipped onto the box, which lowers the cost monotonically (one bound added or
released per iteration). Both count against ``max_iter``; reaching it is
``Status.MAX_ITER``, never a silent answer. Tolerances: a variable is outside its bound by
more than ``tol * (1 + |bound|)``, a multiplier of the wrong sign by more than ``dual_tol``
(default ``tol * max(1, max |P_ii|)``).

:meth:`BoxQPBackend.solve_affine` is the MPC's path: the unconstrained minimiser given as an
affine map ``z_u = G p + h`` of a parameter (the condensed MPC's ``-Kc e_0 - Kd d``), the
working set of the last solve shifted by one stage, the feasibility test, the solve and the
answer in one compiled call that allocates nothing.

The compiled functions are cached on disk (``cache=True``): the first call in a fresh
environment compiles them, later processes load them.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
import scipy.linalg
from numba import njit

from solvers.base import INF, MAX_ITER_LIMIT, QPBackend, Status, dense, refused
from solvers.errors import SolverError, SolverUsageError

__all__ = ["BoxQPBackend", "PDAS_ITERATIONS", "kkt_residual"]

#: Primal-dual active-set iterations before the primal active-set method takes over.
PDAS_ITERATIONS = 12
#: The default tolerance (``tol``) and iteration cap (``max_iter``).
DEFAULT_TOL, DEFAULT_MAX_ITER = 1e-9, 1000
#: The native settings and their defaults (the dual tolerance's: from ``tol`` and P).
_DEFAULTS = {"dual_tol": None, "pdas_iterations": PDAS_ITERATIONS}
# the kernel's status codes
_SOLVED, _MAX_ITER, _ERROR, _NON_FINITE = 1, -4, -2, -8


@njit(cache=True)
def _chol(L, k):
    """Cholesky of the k x k block L[:k, :k] (its lower triangle, in place); False when it
    is not positive definite."""
    for j in range(k):
        s = L[j, j]
        for c in range(j):
            s -= L[j, c] * L[j, c]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        L[j, j] = d
        for r in range(j + 1, k):
            s = L[r, j]
            for c in range(j):
                s -= L[r, c] * L[j, c]
            L[r, j] = s / d
    return True


@njit(cache=True)
def _fwd(L, k, y):
    """y[:k] overwritten with the solution of L w = y (L[:k, :k] lower triangular)."""
    for a in range(k):
        s = y[a]
        for c in range(a):
            s -= L[a, c] * y[c]
        y[a] = s / L[a, a]


@njit(cache=True)
def _bwd(L, k, y):
    """y[:k] overwritten with the solution of L' x = y."""
    for a in range(k - 1, -1, -1):
        s = y[a]
        for r in range(a + 1, k):
            s -= L[r, a] * y[r]
        y[a] = s / L[a, a]


@njit(cache=True)
def _cholesky_solve(L, k, y):
    """Factor the k x k block L[:k, :k] (its lower triangle, in place) and overwrite y[:k]
    with the solution of L L' x = y; False when it is not positive definite."""
    if not _chol(L, k):
        return False
    _fwd(L, k, y)
    _bwd(L, k, y)
    return True


@njit(cache=True)
def _on_set(P, M, zu, q, lb, ub, side, z, mu, act, L, y):
    """The minimiser ``z`` (n,) with the bounds ``side != 0`` held (at lb for -1, ub for +1)
    and their multipliers (the gradient P z + q there) ``mu[:k]`` in the order of
    ``act[:k]`` (the free variables follow in ``act[k:]``); returns k, or -1 when the block
    factorised is not positive definite in floating point. The smaller of the two systems
    is factorised: M[W, W] (k x k) with few bounds held, P[F, F] ((n - k) x (n - k)) with
    few variables free."""
    n = zu.shape[0]
    k = 0
    for i in range(n):
        if side[i] != 0:
            act[k] = i
            k += 1
    f = k
    for i in range(n):
        if side[i] == 0:
            act[f] = i
            f += 1
    if 2 * k <= n:  # z = zu + M[:, W] mu, M[W, W] mu = b_W - zu_W
        for a in range(k):
            ia = act[a]
            for b in range(a + 1):
                L[a, b] = M[ia, act[b]]
            y[a] = (lb[ia] if side[ia] < 0 else ub[ia]) - zu[ia]
        if not _cholesky_solve(L, k, y):
            return -1
        for i in range(n):
            z[i] = zu[i]
        for a in range(k):  # (M symmetric: its rows)
            row, m = act[a], y[a]
            mu[a] = m
            for i in range(n):
                z[i] += M[row, i] * m
        for a in range(k):  # exactly on the held bounds
            i = act[a]
            z[i] = lb[i] if side[i] < 0 else ub[i]
        return k
    # P[F, F] z_F = -(q_F + P[F, W] b_W), mu = (P z + q)_W
    for a in range(k):
        i = act[a]
        z[i] = lb[i] if side[i] < 0 else ub[i]
    nf = n - k
    for a in range(nf):
        ia = act[k + a]
        for b in range(a + 1):
            L[a, b] = P[ia, act[k + b]]
        s = -q[ia]
        for c in range(k):
            s -= P[ia, act[c]] * z[act[c]]
        y[a] = s
    if not _cholesky_solve(L, nf, y):
        return -1
    for a in range(nf):
        z[act[k + a]] = y[a]
    for a in range(k):
        i = act[a]
        s = q[i]
        for j in range(n):
            s += P[i, j] * z[j]
        mu[a] = s
    return k


@njit(cache=True)
def _active_set(P, M, zu, q, lb, ub, fixed, side, z, work, act, L, tol, dtol, max_iter,
                pdas):
    """Solve from the working set ``side`` (n,) int8 (0 free, -1 lower, +1 upper, kept on
    exit) and the unconstrained minimiser ``zu``: (status code, iterations), the answer in
    ``z``; ``zu`` = -M q. ``work`` (4n,) scratch, ``act`` (n,) int64, ``L`` (n, n)
    scratch."""
    n = zu.shape[0]
    mu, x, d, y = work[:n], work[n:2 * n], work[2 * n:3 * n], work[3 * n:]
    for i in range(n):
        if fixed[i]:
            side[i] = -1
    it = 0
    # ---- primal-dual active set
    while it < max_iter and it < pdas:
        it += 1
        k = _on_set(P, M, zu, q, lb, ub, side, z, mu, act, L, y)
        if k < 0:
            return _ERROR, it
        changed = False
        for i in range(n):  # the free variables outside the box join
            if side[i] == 0:
                if z[i] < lb[i] - tol * (1.0 + abs(lb[i])):
                    side[i] = -2
                    changed = True
                elif z[i] > ub[i] + tol * (1.0 + abs(ub[i])):
                    side[i] = 2
                    changed = True
        for a in range(k):  # the held bounds with a multiplier of the wrong sign leave
            i = act[a]
            if not fixed[i] and -side[i] * mu[a] < -dtol:
                side[i] = 0
                changed = True
        for i in range(n):
            if side[i] == 2 or side[i] == -2:
                side[i] //= 2
        if not changed:
            _clip(z, lb, ub)
            return (_SOLVED if _finite(z) else _NON_FINITE), it
    if it >= max_iter:
        return _MAX_ITER, it
    # ---- primal active set, from the iterate clipped onto the box
    for i in range(n):
        x[i] = min(max(z[i], lb[i]), ub[i])
        side[i] = -1 if (fixed[i] or x[i] == lb[i]) else (1 if x[i] == ub[i] else 0)
    while it < max_iter:
        it += 1
        k = _on_set(P, M, zu, q, lb, ub, side, z, mu, act, L, y)
        if k < 0:
            return _ERROR, it
        alpha, block = 1.0, -1
        for i in range(n):
            d[i] = z[i] - x[i]
            if side[i] == 0:
                if d[i] < 0.0 and lb[i] > -INF:
                    a = (lb[i] - x[i]) / d[i]
                    if a < alpha:
                        alpha, block = max(a, 0.0), i
                elif d[i] > 0.0 and ub[i] < INF:
                    a = (ub[i] - x[i]) / d[i]
                    if a < alpha:
                        alpha, block = max(a, 0.0), i
        if block >= 0:  # a step to the first bound in the way, which joins the set
            for i in range(n):
                x[i] += alpha * d[i]
            if d[block] < 0.0:
                side[block], x[block] = -1, lb[block]
            else:
                side[block], x[block] = 1, ub[block]
            continue
        for i in range(n):
            x[i] = z[i]
        worst, out = -dtol, -1
        for a in range(k):
            i = act[a]
            lam = -side[i] * mu[a]
            if not fixed[i] and lam < worst:
                worst, out = lam, i
        if out < 0:
            _clip(z, lb, ub)
            return (_SOLVED if _finite(z) else _NON_FINITE), it
        side[out] = 0
    for i in range(n):
        z[i] = x[i]
    return _MAX_ITER, it


@njit(cache=True)
def _clip(z, lb, ub):
    for i in range(z.shape[0]):
        z[i] = min(max(z[i], lb[i]), ub[i])


@njit(cache=True)
def _finite(v):
    for i in range(v.shape[0]):
        if not np.isfinite(v[i]):
            return False
    return True


@njit(cache=True)
def _inside(zu, lb, ub, tol):
    for i in range(zu.shape[0]):
        if zu[i] < lb[i] - tol * (1.0 + abs(lb[i])) or zu[i] > ub[i] + tol * (1.0 + abs(ub[i])):
            return False
    return True


# The packed workspace: one float array W and one int array I hold every vector and matrix
# of a problem, so that a compiled call takes few arguments (numba's dispatch costs per
# argument). The Python side holds views of them (BoxQPBackend._allocate).
#   I = [n, kp, max_iter, pdas_iterations, side (n), fixed (n), act (n)]
#   W = [tol, dtol, P (n, n), M (n, n), L (n, n), G (n, kp), Gq (n, kp), h, hq, q, lb, ub,
#        z, zu (n each), work (4n)]
_FLOATS = (("P", 2), ("M", 2), ("L", 2), ("G", 1), ("Gq", 1), ("h", 0), ("hq", 0), ("q", 0),
           ("lb", 0), ("ub", 0), ("z", 0), ("zu", 0), ("work", -4))
_INTS = ("side", "fixed", "act")


def _sizes(n, kp):
    """The sizes of the float blocks of the workspace."""
    return {name: n * n if d == 2 else n * kp if d == 1 else n if d == 0 else -d * n
            for name, d in _FLOATS}


@njit(cache=True)
def _unpack(W, I):
    """The views of the packed workspace (layout above)."""
    n, kp = I[0], I[1]
    o, nn = 2, n * n
    P = W[o:o + nn].reshape((n, n))
    M = W[o + nn:o + 2 * nn].reshape((n, n))
    L = W[o + 2 * nn:o + 3 * nn].reshape((n, n))
    o += 3 * nn
    G = W[o:o + n * kp].reshape((n, kp))
    Gq = W[o + n * kp:o + 2 * n * kp].reshape((n, kp))
    o += 2 * n * kp
    h, hq, q, lb, ub = W[o:o + n], W[o + n:o + 2 * n], W[o + 2 * n:o + 3 * n], \
        W[o + 3 * n:o + 4 * n], W[o + 4 * n:o + 5 * n]
    z, zu, work = W[o + 5 * n:o + 6 * n], W[o + 6 * n:o + 7 * n], W[o + 7 * n:o + 11 * n]
    side, fixed, act = I[4:4 + n], I[4 + n:4 + 2 * n], I[4 + 2 * n:4 + 3 * n]
    return P, M, L, G, Gq, h, hq, q, lb, ub, z, zu, work, side, fixed, act


@njit(cache=True)
def _take(zu, z, lb, ub, side, fixed):
    """The unconstrained minimiser as the answer: no bound held but the fixed ones."""
    for i in range(zu.shape[0]):
        z[i] = min(max(zu[i], lb[i]), ub[i])
        side[i] = -1 if fixed[i] else 0


@njit(cache=True)
def _solve_q(W, I):
    """The solve of the workspace's ``q`` from the kept working set: zu = -M q; a zu inside
    the box is the answer, else :func:`_active_set`. (status code, iterations)."""
    P, M, L, G, Gq, h, hq, q, lb, ub, z, zu, work, side, fixed, act = _unpack(W, I)
    n, tol = zu.shape[0], W[0]
    for i in range(n):
        s = 0.0
        for j in range(n):
            s -= M[i, j] * q[j]
        zu[i] = s
    if not _finite(zu):
        return _NON_FINITE, 0
    if _inside(zu, lb, ub, tol):
        _take(zu, z, lb, ub, side, fixed)
        return _SOLVED, 0
    return _active_set(P, M, zu, q, lb, ub, fixed, side, z, work, act, L, tol, W[1], I[2],
                       I[3])


@njit(cache=True)
def _affine(W, I, p, shift, shortcut):
    """The solve whose unconstrained minimiser is zu = G p + h (G (n, kp), h (n,), p (kp,);
    its q = Gq p + hq = -P zu): the working set shifted by ``shift`` entries first (the last
    ``shift`` kept; -1: cleared), a feasible zu taken as it is when ``shortcut``; (status
    code, iterations), NON_FINITE for a zu or a q that overflows."""
    P, M, L, G, Gq, h, hq, q, lb, ub, z, zu, work, side, fixed, act = _unpack(W, I)
    n, kp, tol = zu.shape[0], I[1], W[0]
    for i in range(n):
        s = h[i]
        for j in range(kp):
            s += G[i, j] * p[j]
        zu[i] = s
    if not _finite(zu):  # (a parameter or a map that overflows)
        return _NON_FINITE, 0
    if shortcut and _inside(zu, lb, ub, tol):
        _take(zu, z, lb, ub, side, fixed)
        return _SOLVED, 0
    for i in range(n):
        s = hq[i]
        for j in range(kp):
            s += Gq[i, j] * p[j]
        q[i] = s
    if not _finite(q):
        return _NON_FINITE, 0
    if shift < 0:
        for i in range(n):
            side[i] = 0
    elif shift > 0:
        for i in range(n - shift):
            side[i] = side[i + shift]
    for i in range(n):  # (a side whose bound is open is no side)
        if (side[i] < 0 and lb[i] <= -INF) or (side[i] > 0 and ub[i] >= INF):
            side[i] = 0
    return _active_set(P, M, zu, q, lb, ub, fixed, side, z, work, act, L, tol, W[1], I[2],
                       I[3])


def kkt_residual(P: np.ndarray, q: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                 z: np.ndarray) -> float:
    """The largest violation of the box QP's KKT conditions at ``z`` (n,): the distance
    outside [lb, ub] and the gradient ``g = P z + q`` (n,) where it points out of the box's
    tangent cone (g_i != 0 off a bound, g_i < 0 at lb, g_i > 0 at ub; lb = ub fixes z_i):
    the projected gradient ``z - clip(z - g, lb, ub)``'s size, which is 0 exactly at the
    optimum. For tests and checks."""
    g = P @ z + q
    outside = np.maximum(lb - z, 0.0) + np.maximum(z - ub, 0.0)
    projected = z - np.clip(z - g, lb, ub)
    return float(max(np.abs(outside).max(initial=0.0), np.abs(projected).max(initial=0.0)))


class BoxQPBackend(QPBackend):
    """The box-constrained QP (no rows of ``A``), dense ``P`` positive definite; ``tol``
    (default 1e-9) is the primal and, scaled by ``P``'s largest diagonal entry, the dual
    tolerance; ``max_iter`` (default 1000) caps the active-set iterations of a solve;
    ``time_limit``: an iteration cap sized from it (:meth:`QPBackend._capped_solve`), on the
    :meth:`solve` path; :meth:`solve_affine` has the caller's own time budget. The working
    set of a solve is the next one's start (the warm start); ``warm_start(x)`` replaces it by
    the bounds active at ``x``.

    Raises (at setup)
    -----------------
    SolverUsageError
        ``A`` with rows: the back end solves the box alone (state bounds, rate limits or
        general rows need another back end, e.g. ``daqp``).
    SolverError
        ``P`` not positive definite.
    """

    name = "boxqp"
    takes_rows = False
    updates_exactly = True
    STATUS_MAP = {_SOLVED: Status.SOLVED, _MAX_ITER: Status.MAX_ITER, _ERROR: Status.ERROR,
                  _NON_FINITE: Status.NON_FINITE, "time_limit": Status.TIME_LIMIT}
    generic_names = (("tol",), "max_iter", None)
    _STATUS = dict(STATUS_MAP)
    # the views of the packed workspace (module comment; _allocate)
    P: np.ndarray
    M: np.ndarray
    G: np.ndarray
    Gq: np.ndarray
    h: np.ndarray
    hq: np.ndarray
    q: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    z: np.ndarray  # the answer of the last solve (n,)
    side: np.ndarray  # the working set (n,): 0 free, -1 at lb, +1 at ub
    fixed: np.ndarray

    def native_settings(self) -> frozenset[str]:
        """``dual_tol`` (float > 0), ``pdas_iterations`` (int >= 0: the primal-dual
        iterations before the primal method takes over)."""
        return frozenset(_DEFAULTS)

    def _check_values(self, native):
        for key, value in native.items():
            real = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
            if key == "dual_tol":
                ok = real and math.isfinite(value) and value > 0
            else:
                ok = (isinstance(value, numbers.Integral) and not isinstance(value, bool)
                      and 0 <= value <= MAX_ITER_LIMIT)
            if not ok:
                raise refused(self.name, key, value, _DEFAULTS[key])

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()  # (the views are made again from the workspace)
        for name in state.pop("_views", {}):
            del state[name]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if "_W" in state:
            self._bind(self._W, self._I)

    def setup(self, P: Any, q: Any, A: Any = None, l: Any = None, u: Any = None,
              lb: Any = None, ub: Any = None, soft: Any = None) -> None:
        """As :meth:`QPBackend.setup`, the box alone: ``A`` None or without rows."""
        rows = 0 if A is None else A.shape[0]
        if rows or l is not None and np.size(l) or u is not None and np.size(u):
            raise SolverUsageError(
                f"{self.name}: solves the box-constrained QP alone (lb <= z <= ub), got "
                f"{rows} rows of A: state bounds, rate limits or other rows need another "
                "back end (e.g. daqp)")
        super().setup(P, q, None, None, None, lb, ub, soft)

    def _setup(self, P, q, A, l, u, lb, ub):
        n, given = self.n, P
        factor = getattr(self, "_factor", None)
        if factor is not None and factor[0] is given:  # (reset, spawn: P as set up)
            P, M = factor[1], factor[2]
        else:
            P = dense(P)
            try:
                cho = scipy.linalg.cho_factor(0.5 * (P + P.T))
            except np.linalg.LinAlgError:
                raise SolverError(f"{self.name}: P must be positive definite") from None
            M = scipy.linalg.cho_solve(cho, np.eye(n))
            self._factor = (given, P, M)  # P's factorisation made once per problem
        tol = DEFAULT_TOL if self.tol is None else self.tol
        cap = DEFAULT_MAX_ITER if self.max_iter is None else self.max_iter
        # (the affine map of solve_affine outlives a reset: it is no warm start)
        G, h = getattr(self, "G", np.zeros((n, 0))), getattr(self, "h", np.zeros(n))
        self._allocate(G.shape[1])
        dual = self.native.get("dual_tol", tol * max(1.0, float(np.abs(np.diag(P)).max(
            initial=0.0))))
        self._W[:2] = tol, dual
        self._I[:4] = n, G.shape[1], cap, self.native.get("pdas_iterations", PDAS_ITERATIONS)
        self._cap = cap
        self.P[:], self.M[:] = P, 0.5 * (M + M.T)
        self.q[:], self.lb[:], self.ub[:] = q, lb, ub
        self.fixed[:] = self.lb == self.ub
        self._set_map(G, h)

    def _allocate(self, kp: int) -> None:
        """A new packed workspace (module comment) for a map of ``kp`` parameters, the
        values of the last one copied over (those of G and Gq excepted); its views as
        attributes (``P``, ``M``, ``lb``, ``ub``, ``q``, ``z``, ``side``, ...)."""
        n, old = self.n, getattr(self, "_views", {})
        W = np.zeros(2 + sum(_sizes(n, kp).values()))
        I = np.zeros(4 + len(_INTS) * n, dtype=np.int64)
        if old:
            W[:2], I[:4] = self._W[:2], self._I[:4]
        I[:2] = n, kp
        views = self._bind(W, I)
        for name, v in old.items():
            if v.shape == views[name].shape:
                views[name][...] = v

    def _bind(self, W: np.ndarray, I: np.ndarray) -> dict[str, np.ndarray]:
        """Take the workspace (W, I) and set its views as attributes."""
        n, kp = int(I[0]), int(I[1])
        sizes, views, o = _sizes(n, kp), {}, 2
        for name, d in _FLOATS:
            v = W[o:o + sizes[name]]
            views[name] = v.reshape(n, n if d == 2 else kp) if d in (1, 2) else v
            o += sizes[name]
        for j, name in enumerate(_INTS):
            views[name] = I[4 + j * n:4 + (j + 1) * n]
        self._W, self._I, self._views = W, I, views
        for name, v in views.items():
            setattr(self, name, v)
        return views

    def _update(self, q, l, u, lb, ub):
        if q is not None:
            self.q[:] = q
        if lb is not None or ub is not None:
            kept = self._kept
            self.lb[:], self.ub[:] = kept["lb"], kept["ub"]
            self.fixed[:] = self.lb == self.ub

    def warm_start(self, x: np.ndarray | None = None, y: np.ndarray | None = None) -> None:
        """The next solve starts from the bounds active at ``x`` (n,) (within 1e-9 relative)."""
        if x is None:
            return
        x = np.asarray(x, dtype=float)
        tol = 1e-9 * (1.0 + np.abs(x))
        side = np.where(np.abs(x - self.ub) <= tol, 1, 0)
        side[np.abs(x - self.lb) <= tol] = -1
        self.side[:] = side

    def _solve(self):
        def run(cap):
            self._I[2] = cap
            code, it = _solve_q(self._W, self._I)
            return (self.z.copy() if code == _SOLVED else None), code, it, it

        try:
            return self._capped_solve(run, _MAX_ITER)
        finally:
            self._I[2] = self._cap

    # ---- the MPC's path ------------------------------------------------------------------
    def set_affine(self, G: np.ndarray, h: np.ndarray) -> None:
        """The unconstrained minimiser as an affine map of a parameter: ``z_u = G p + h``,
        ``G`` (n, k), ``h`` (n,) (for :meth:`solve_affine`; its ``q`` is ``-P z_u``).

        Raises
        ------
        SolverUsageError
            Before setup, or ``G``/``h`` of the wrong shape or not finite.
        """
        self._require_setup("set_affine")
        G, h = np.asarray(G, dtype=float), np.asarray(h, dtype=float)
        if G.ndim != 2 or G.shape[0] != self.n or h.shape != (self.n,):
            raise SolverUsageError(f"{self.name}: set_affine takes G ({self.n}, k) and h "
                                   f"({self.n},), got {G.shape} and {h.shape}")
        if not (np.isfinite(G).all() and np.isfinite(h).all()):
            raise SolverUsageError(f"{self.name}: set_affine's G and h must be finite")
        if G.shape[1] != self._I[1]:
            self._allocate(G.shape[1])
        self._set_map(G, h)

    def _set_map(self, G, h):
        self.G[:], self.h[:] = G, h
        self.Gq[:], self.hq[:] = -(self.P @ G), -(self.P @ h)

    def solve_affine(self, p: np.ndarray, shift: int = 0,
                     shortcut: bool = True) -> tuple[Status, int]:
        """Solve the QP whose unconstrained minimiser is ``G p + h`` (:meth:`set_affine`),
        ``p`` (k,) float64: the working set of the last solve shifted by ``shift`` entries
        first (0 as it is, -1 cleared), and a feasible minimiser taken as it is when
        ``shortcut`` (0 iterations). Returns (status, iterations), the answer in :attr:`z`
        (n,), a buffer the next solve overwrites; ``max_iter`` caps the iterations (the
        caller keeps its own time budget). The bounds are the last :meth:`update`'s (not
        crossed: the caller's check)."""
        code, it = _affine(self._W, self._I, p, shift, shortcut)
        return self._STATUS[code], it
