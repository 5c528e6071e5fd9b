"""``"proxqp"``: ProxQP (proxsuite), dense, with native box constraints.

Rows with ``l == u`` go to ProxQP's equality block, the others to its inequality block;
every solve after the first starts from the previous result (the warm start).

ProxQP has no time limit of its own, and its default caps (10000 outer iterations of up to
1500 inner ones) let a badly scaled problem run for minutes. The defaults here are 200 outer
iterations of at most 100 inner ones (room above what the closed-loop MPC problems of the
tests take, docs/mpc.md; a problem that needs more mostly fails under ProxQP's own caps
too). ``time_limit`` sizes the outer cap from the first solve on: a first run of one outer
iteration measures the pace, and the solve goes on from its result
(:meth:`~solvers.base.QPBackend._capped_solve`).

A ProxQP back end refuses to be pickled (``TypeError``): proxsuite's workspace crashes the
process when pickled.
"""

import functools

import proxsuite

from solvers.base import QPBackend, Status, dense, public_attributes, try_settings

__all__ = ["ProxQPBackend"]

_O = proxsuite.proxqp.QPSolverOutput
_WARM = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
_DEFAULT_MAX_ITER, _DEFAULT_MAX_ITER_IN = 200, 100


def _scratch_settings():
    return proxsuite.proxqp.dense.QP(1, 0, 0, True).settings


@functools.cache
def _setting_names():
    return frozenset(public_attributes(_scratch_settings()))


class ProxQPBackend(QPBackend):
    """ProxQP dense. Default ``eps_abs = 1e-9`` on residuals and duality gap; ``tol``
    overrides; ``max_iter`` caps the outer iterations (see the module docstring)."""

    name = "proxqp"
    # Dense, but the condensed MPC with soft state bounds (the exact penalty's slacks in a
    # dense Hessian) runs into the iteration cap more often than the sparse form
    # (`solvers compare`'s lander-bounds; docs/mpc.md).
    prefers_dense_form = False
    STATUS_MAP = {
        _O.PROXQP_SOLVED: Status.SOLVED,
        _O.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: Status.INFEASIBLE,
        _O.PROXQP_MAX_ITER_REACHED: Status.MAX_ITER,
        _O.PROXQP_PRIMAL_INFEASIBLE: Status.INFEASIBLE,
        _O.PROXQP_DUAL_INFEASIBLE: Status.UNBOUNDED,
        "time_limit": Status.TIME_LIMIT,  # the iteration cap sized from time_limit was hit
    }
    # (its names, for the wrappers that reach ProxQP; _setup sets them itself: no time limit)
    generic_names = (("eps_abs", "eps_rel"), "max_iter", None)
    native_settings = staticmethod(_setting_names)

    def __reduce__(self):
        raise TypeError("proxqp: a ProxQP back end is not picklable (proxsuite's workspace "
                        "crashes the process when pickled); build another with "
                        "solvers.get('proxqp')")

    def __copy__(self):  # (copy.copy would go through __reduce__; spawn copies)
        other = object.__new__(type(self))
        other.__dict__.update(self.__dict__)
        return other

    def _check_values(self, native):
        try_settings(self.name, _scratch_settings(), native)

    def _setup(self, P, q, A, l, u, lb, ub):
        A_eq, b, A_in, l_in, u_in, lb, ub = self._split_rows(dense(A), l, u, lb, ub)
        self._qp = proxsuite.proxqp.dense.QP(self.n, len(b), len(l_in), True)
        st = self._qp.settings
        st.eps_abs, st.eps_rel = (1e-9, 0.0) if self.tol is None else (self.tol, self.tol)
        # a warm-started ProxQP stops early on the residuals alone: check the gap too
        st.check_duality_gap, st.eps_duality_gap_abs = True, st.eps_abs
        # its default infeasibility test fires on feasible warm-started MPC problems
        st.eps_primal_inf = 1e-12
        st.max_iter = _DEFAULT_MAX_ITER if self.max_iter is None else self.max_iter
        st.max_iter_in = _DEFAULT_MAX_ITER_IN
        for key, value in self.native.items():
            setattr(st, key, value)
        self._cap = st.max_iter
        # ProxQP crashes on empty (0, n) blocks: pass None for an absent block.
        eq_block = (A_eq, b) if len(b) else (None, None)
        in_block = (A_in, l_in, u_in) if len(l_in) else (None,) * 3
        self._qp.init(dense(P), q, *eq_block, *in_block, lb, ub)

    def _update(self, q, l, u, lb, ub):
        if not self.m:  # no row bounds (ProxQP crashes on empty blocks)
            l = u = None
        names = ("g", "b", "l", "u", "l_box", "u_box")
        self._qp.update(**self._split_update(names, q, l, u, lb, ub))

    def _solve(self):
        def run(cap):
            self._qp.settings.max_iter = cap
            self._qp.solve()
            # Only now is there a previous result; asking for it earlier crashes ProxQP 0.8.
            self._qp.settings.initial_guess = _WARM
            info = self._qp.results.info
            return self._qp.results.x.copy(), info.status, info.iter, info.iter_ext

        return self._capped_solve(run, _O.PROXQP_MAX_ITER_REACHED)
