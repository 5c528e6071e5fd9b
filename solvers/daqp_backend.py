"""``"daqp"``: the dual active-set solver DAQP on a dense QP, through its reusable workspace.

``daqp.Model`` keeps the factorisation of ``P`` and the active set of the last solve, so a
re-solve after ``update(f=...)`` starts from the previous active set (the warm start) and
allocates nothing. ``warm_start(x)`` replaces that guess by the bounds active at ``x``.

Soft rows (``setup(..., soft=...)``) are DAQP's own soft constraints, with a linear and a
quadratic weight per row: the problem with slacks, without slack variables. For a solve from
an empty working set (after setup, reset or a warm start), each side of a row that the
simple bounds alone keep satisfied (its range over the box lies inside, by a margin of
DAQP's primal tolerance) is handed over as absent: the answer is the same, and DAQP's dual
iterates, which leave the box, never add it, so a cold solve takes fewer iterations
(docs/mpc.md has the figures). From a working set kept from the last solve the rows go as
they are (there the test costs more than it saves).
"""

from __future__ import annotations

import functools

import daqp
import numpy as np

from solvers.base import INF, QPBackend, Status, dense, refused

__all__ = ["DAQPBackend"]

# DAQP's sense flags
_ACTIVE, _LOWER, _EQUALITY, _SOFT = 1, 2, 5, 8  # equality = active | immutable


@functools.cache
def _setting_names():
    return frozenset(daqp.Model().settings)


def row_range(A: np.ndarray, absA: np.ndarray, lb: np.ndarray,
              ub: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (m,): the smallest and largest value of the rows of ``A`` (m, n) over the box
    lb <= z <= ub (n,) (``absA`` = |A|); -inf / inf for a row that has a nonzero entry on a
    variable with an open side."""
    closed = (lb > -INF) & (ub < INF)
    lo, hi = np.where(closed, lb, 0.0), np.where(closed, ub, 0.0)
    mid, rad = A @ (0.5 * (lo + hi)), absA @ (0.5 * (hi - lo))
    rad[(absA[:, ~closed] > 0).any(axis=1)] = np.inf
    return mid - rad, mid + rad


class DAQPBackend(QPBackend):
    """Direct DAQP (dense). ``tol`` sets ``primal_tol``; ``max_iter`` is DAQP's
    ``iter_limit`` (default 10000), ``time_limit`` its own time limit."""

    name = "daqp"
    takes_soft_rows = True
    updates_exactly = True
    # exitflags (daqp docs): 1 optimal, 2 soft optimal, -1 infeasible, -2 cycling,
    # -3 unbounded, -4 iteration limit, -5 nonconvex, -6 initial active set infeasible,
    # -7 time limit
    STATUS_MAP = {
        1: Status.SOLVED, 2: Status.SOLVED, -1: Status.INFEASIBLE, -2: Status.ERROR,
        -3: Status.UNBOUNDED, -4: Status.MAX_ITER, -5: Status.ERROR, -6: Status.ERROR,
        -7: Status.TIME_LIMIT,
    }
    generic_names = (("primal_tol",), "iter_limit", "time_limit")
    native_settings = staticmethod(_setting_names)

    def _check_values(self, native):
        scratch = daqp.Model()  # its settings are a dict, checked as a whole when set
        for key, value in native.items():
            try:
                scratch.settings = {key: value}
            except (TypeError, ValueError, OverflowError) as exc:
                raise refused(self.name, key, value, daqp.Model().settings[key]) from exc

    def _setup(self, P, q, A, l, u, lb, ub):
        n, m = self.n, self.m
        self._P, self._A = dense(P), dense(A)
        self._absA = np.abs(self._A)
        self._sense = np.zeros(n + m, dtype=np.int32)
        self._sense[n:][l == u] = _EQUALITY
        if self._soft is not None:
            self._sense[n + self._soft[0]] |= _SOFT
        self._q = np.array(q, dtype=float)
        self._fixed = l == u  # equality rows: never relaxed
        self._range = row_range(self._A, self._absA, lb, ub)
        # DAQP takes the simple bounds first, then the rows of A.
        self._bu, self._bl = np.concatenate([ub, u]), np.concatenate([lb, l])
        self._install()

    def _install(self):
        """A new DAQP model of the problem as it stands. DAQP refuses one whose bounds it
        finds infeasible (a zero row of A whose bounds exclude 0): ``_flag`` keeps DAQP's
        flag then, which the solves report, and the next update installs it again."""
        self._model = daqp.Model()
        settings = self._translated()
        if settings:
            self._model.settings = settings
        tol = max(self._model.settings["primal_tol"], 1e-6)
        self._margin = tol * (1.0 + self._absA.sum(axis=1))
        self._cold = True
        self._relax_rows()
        self._flag, _ = self._model.setup(self._P, self._q, self._A, self._bu, self._bl,
                                          self._sense)
        self._installed = self._flag >= 0
        if self._installed and self._soft is not None:
            self._soften(*self._soft)

    def _soften(self, rows, linear, quadratic):
        """Give DAQP the weights of the soft rows: w s + s^2 / (2 rho) per side."""
        rho, w = np.zeros(self.n + self.m), np.zeros(self.n + self.m)
        rho[self.n + rows], w[self.n + rows] = 0.5 / quadratic, linear
        self._model.soft_weights(rho_l=rho, rho_u=rho, w_l=w, w_u=w)

    def _relax_rows(self):
        """Before a solve from an empty working set (``_cold``), hand over as absent (+-INF)
        each side of an inequality row that the box keeps satisfied (its range within the
        bound by the margin)."""
        if not (self.m and self._cold):
            return
        n, (lo, hi), free = self.n, self._range, ~self._fixed
        bl, bu = self._bl[n:], self._bu[n:]
        bl[(lo > bl + self._margin) & free] = -INF
        bu[(hi < bu - self._margin) & free] = INF

    def _update(self, q, l, u, lb, ub):
        if q is not None:
            self._q[:] = q
        bounds = {}
        if not (l is u is lb is ub is None):  # all of them afresh from the kept bounds
            kept, n = self._kept, self.n
            if lb is not None or ub is not None:
                self._range = row_range(self._A, self._absA, kept["lb"], kept["ub"])
            # (clamped: DAQP answers NaN to an infinity)
            np.maximum(kept["lb"], -INF, out=self._bl[:n])
            np.maximum(kept["l"], -INF, out=self._bl[n:])
            np.minimum(kept["ub"], INF, out=self._bu[:n])
            np.minimum(kept["u"], INF, out=self._bu[n:])
            self._relax_rows()
            bounds = {"bupper": self._bu, "blower": self._bl}
        if not self._installed:
            self._install()
            return
        # a negative flag: DAQP found the bounds infeasible and did not take the update
        self._flag = min(self._model.update(f=self._q, **bounds), 0)

    def warm_start(self, x: np.ndarray | None = None, y: np.ndarray | None = None) -> None:
        if x is None:
            return
        n = self.n
        sense = self._sense.copy()
        tol = 1e-9 * (1.0 + np.abs(x))
        at_up, at_lo = np.abs(x - self._bu[:n]) <= tol, np.abs(x - self._bl[:n]) <= tol
        sense[:n][at_up] |= _ACTIVE
        sense[:n][at_lo & ~at_up] |= _ACTIVE | _LOWER
        if self._installed:
            self._model.update(sense=sense)
        self._cold = True

    def _solve(self):
        if self._flag < 0:
            return None, self._flag, 0
        x, _, flag, info = self._model.solve()
        self._cold = False
        return x, flag, info["iterations"]
