"""``"piqp"``: the proximal interior-point solver PIQP, dense or sparse as ``P`` is given."""

import numpy as np
import piqp
import scipy.sparse as sp

from .base import QPBackend, Status, dense, with_inf

__all__ = ["PIQPBackend"]

_S = piqp.Status


class PIQPBackend(QPBackend):
    """PIQP. Default ``eps_abs = eps_rel = 1e-8``; ``tol`` overrides both."""

    name = "piqp"
    STATUS_MAP = {
        _S.PIQP_SOLVED: Status.SOLVED,
        _S.PIQP_MAX_ITER_REACHED: Status.MAX_ITER,
        _S.PIQP_PRIMAL_INFEASIBLE: Status.INFEASIBLE,
        _S.PIQP_DUAL_INFEASIBLE: Status.UNBOUNDED,
        _S.PIQP_NUMERICS: Status.ERROR,
        _S.PIQP_UNSOLVED: Status.ERROR,
        _S.PIQP_INVALID_SETTINGS: Status.ERROR,
    }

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
        if self.max_iter is not None:
            st.max_iter = int(self.max_iter)
        for key, value in self.native.items():
            setattr(st, key, value)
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
        status = self._solver.solve()
        res = self._solver.result
        return res.x.copy(), status, res.info.iter
