"""``"daqp"``: the dual active-set solver DAQP on a dense QP, through its reusable workspace.

``daqp.Model`` keeps the factorisation of ``P`` and the active set of the last solve, so a
re-solve after ``update(f=...)`` starts from the previous active set (the warm start) and
allocates nothing. ``warm_start(x)`` replaces that guess by the bounds active at ``x``.
"""

import functools

import daqp
import numpy as np

from .base import QPBackend, Status, dense, refused

__all__ = ["DAQPBackend"]

# DAQP's sense flags
_ACTIVE, _LOWER, _EQUALITY = 1, 2, 5  # equality = active | immutable


@functools.cache
def _setting_names():
    return frozenset(daqp.Model().settings)


class DAQPBackend(QPBackend):
    """Direct DAQP (dense). ``tol`` sets ``primal_tol``; ``max_iter`` is DAQP's
    ``iter_limit`` (default 10000), ``time_limit`` its own time limit."""

    name = "daqp"
    # exitflags (daqp docs): 1 optimal, 2 soft optimal, -1 infeasible, -2 cycling,
    # -3 unbounded, -4 iteration limit, -5 nonconvex, -6 initial active set infeasible,
    # -7 time limit
    STATUS_MAP = {
        1: Status.SOLVED, 2: Status.SOLVED, -1: Status.INFEASIBLE, -2: Status.ERROR,
        -3: Status.UNBOUNDED, -4: Status.MAX_ITER, -5: Status.ERROR, -6: Status.ERROR,
        -7: Status.TIME_LIMIT,
    }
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
        # DAQP takes the simple bounds first, then the rows of A.
        self._bu, self._bl = np.concatenate([ub, u]), np.concatenate([lb, l])
        self._sense = np.zeros(n + m, dtype=np.int32)
        self._sense[n:][l == u] = _EQUALITY
        self._q = np.array(q, dtype=float)
        self._model = daqp.Model()
        settings = self._translated("daqp")
        if settings:
            self._model.settings = settings
        flag, _ = self._model.setup(dense(P), self._q, dense(A), self._bu, self._bl, self._sense)
        self._setup_flag = flag

    def _update(self, q, l, u, lb, ub):
        bounds = {}
        if not (l is u is lb is ub is None):  # all of them afresh from the kept bounds
            kept = self._kept
            np.concatenate([kept["lb"], kept["l"]], out=self._bl)
            np.concatenate([kept["ub"], kept["u"]], out=self._bu)
            bounds = {"bupper": self._bu, "blower": self._bl}
        self._model.update(f=q, **bounds)

    def warm_start(self, x=None, y=None):
        if x is None:
            return
        n = self.n
        sense = self._sense.copy()
        tol = 1e-9 * (1.0 + np.abs(x))
        at_up, at_lo = np.abs(x - self._bu[:n]) <= tol, np.abs(x - self._bl[:n]) <= tol
        sense[:n][at_up] |= _ACTIVE
        sense[:n][at_lo & ~at_up] |= _ACTIVE | _LOWER
        self._model.update(sense=sense)

    def _solve(self):
        if self._setup_flag < 0:
            return None, self._setup_flag, 0
        x, _, flag, info = self._model.solve()
        return x, flag, info["iterations"]
