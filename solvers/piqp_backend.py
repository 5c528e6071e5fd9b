"""``"piqp"``: the proximal interior-point solver PIQP, dense or sparse as ``P`` is given.

PIQP has no time limit of its own. With ``time_limit`` the iteration cap of each solve is
sized from it: the time limit over the longest time per iteration seen so far (the first
solve runs under the plain cap, 250 by default); a solve stopped by that smaller cap reports
``Status.TIME_LIMIT``.
"""

import functools
import time

import numpy as np
import piqp
import scipy.sparse as sp

from .base import QPBackend, Status, dense, public_attributes, try_settings, with_inf

__all__ = ["PIQPBackend"]

_S = piqp.Status
_DEFAULT_MAX_ITER = 250  # PIQP's own


@functools.cache
def piqp_setting_names():
    """The names of PIQP's settings (dense and sparse solver)."""
    return frozenset(public_attributes(piqp.DenseSolver().settings)
                     | public_attributes(piqp.SparseSolver().settings))


class PIQPBackend(QPBackend):
    """PIQP. Default ``eps_abs = eps_rel = 1e-8``; ``tol`` overrides both; ``max_iter`` caps
    the iterations (default 250), ``time_limit`` sizes the cap (see the module docstring)."""

    name = "piqp"
    holds_dense = False  # the sparse solver for a sparse problem
    STATUS_MAP = {
        _S.PIQP_SOLVED: Status.SOLVED,
        _S.PIQP_MAX_ITER_REACHED: Status.MAX_ITER,
        _S.PIQP_PRIMAL_INFEASIBLE: Status.INFEASIBLE,
        _S.PIQP_DUAL_INFEASIBLE: Status.UNBOUNDED,
        _S.PIQP_NUMERICS: Status.ERROR,
        _S.PIQP_UNSOLVED: Status.ERROR,
        _S.PIQP_INVALID_SETTINGS: Status.ERROR,
        "time_limit": Status.TIME_LIMIT,  # the iteration cap sized from time_limit was hit
    }

    def native_settings(self):
        return piqp_setting_names()

    def _check_values(self, native):
        try_settings(self.name, piqp.SparseSolver().settings, native)

    def _setup(self, P, q, A, l, u, lb, ub):
        is_sparse = sp.issparse(P)
        if is_sparse:
            conv = lambda M: sp.csc_matrix(M)  # noqa: E731
            self._solver = piqp.SparseSolver()
        else:
            # (the condensed form's constraint matrix may be sparse beside a dense P)
            conv = lambda M: np.asfortranarray(dense(M))  # noqa: E731
            self._solver = piqp.DenseSolver()
        A = np.zeros((0, self.n)) if A is None else A
        self._eq = l == u
        A_eq, A_in = A[self._eq], A[~self._eq]
        st = self._solver.settings
        st.eps_abs = st.eps_rel = 1e-8 if self.tol is None else self.tol
        st.max_iter = _DEFAULT_MAX_ITER if self.max_iter is None else self.max_iter
        for key, value in self.native.items():
            setattr(st, key, value)
        self._cap = st.max_iter
        P = sp.triu(P, format="csc") if is_sparse else P
        self._solver.setup(conv(P), q, conv(A_eq), l[self._eq], conv(A_in), with_inf(l[~self._eq]),
                           with_inf(u[~self._eq]), with_inf(lb), with_inf(ub))

    def _update(self, q, l, u, lb, ub):
        eq, kw = self._eq, {}
        if q is not None:
            kw["c"] = np.asarray(q, dtype=float)
        if l is not None:
            kw["b"], kw["h_l"] = l[eq], with_inf(l[~eq])
        if u is not None:
            kw["h_u"] = with_inf(u[~eq])
        if lb is not None:
            kw["x_l"] = with_inf(lb)
        if ub is not None:
            kw["x_u"] = with_inf(ub)
        self._solver.update(**kw)

    def _solve(self):
        st = self._solver.settings
        st.max_iter = self._sized_cap(self._cap)
        t0 = time.perf_counter()
        status = self._solver.solve()
        res = self._solver.result
        self._record_pace(time.perf_counter() - t0, res.info.iter)
        if status == _S.PIQP_MAX_ITER_REACHED and st.max_iter < self._cap:
            status = "time_limit"
        return res.x.copy(), status, res.info.iter
