"""``"piqp"``: the proximal interior-point solver PIQP, dense or sparse as ``P`` is given."""

import functools

import numpy as np
import piqp
import scipy.sparse as sp

from solvers.base import QPBackend, Status, dense, public_attributes, try_settings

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
    the iterations (default 250); PIQP has no time limit of its own, ``time_limit`` sizes the
    cap (see :meth:`~solvers.base.QPBackend._capped_solve`)."""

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
    # (its names, for the wrappers that reach PIQP; _setup sets them itself: no time limit)
    generic_names = (("eps_abs", "eps_rel"), "max_iter", None)
    native_settings = staticmethod(piqp_setting_names)

    def _check_values(self, native):
        try_settings(self.name, piqp.SparseSolver().settings, native)

    def _setup(self, P, q, A, l, u, lb, ub):
        if sp.issparse(P):
            conv = sp.csc_matrix
            P = sp.triu(P, format="csc")
            self._solver = piqp.SparseSolver()
        else:
            # (the condensed form's constraint matrix may be sparse beside a dense P)
            conv = lambda M: np.asfortranarray(dense(M))  # noqa: E731
            self._solver = piqp.DenseSolver()
        A_eq, b, A_in, *bounds = self._split_rows(A, l, u, lb, ub)
        st = self._solver.settings
        st.eps_abs = st.eps_rel = 1e-8 if self.tol is None else self.tol
        st.max_iter = _DEFAULT_MAX_ITER if self.max_iter is None else self.max_iter
        for key, value in self.native.items():
            setattr(st, key, value)
        self._cap = st.max_iter
        self._solver.setup(conv(P), q, conv(A_eq), b, conv(A_in), *bounds)

    def _update(self, q, l, u, lb, ub):
        names = ("c", "b", "h_l", "h_u", "x_l", "x_u")
        self._solver.update(**self._split_update(names, q, l, u, lb, ub))

    def _solve(self):
        def run(cap):
            self._solver.settings.max_iter = cap
            status = self._solver.solve()
            res = self._solver.result
            return res.x.copy(), status, res.info.iter, res.info.iter

        return self._capped_solve(run, _S.PIQP_MAX_ITER_REACHED)
