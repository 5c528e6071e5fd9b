"""``"osqp"``: OSQP called directly on the sparse problem, set up once, ``update()`` per step.

Simple bounds become identity rows appended to ``A`` (OSQP has none of its own), only for
the variables that have a finite bound at setup. A problem OSQP refuses at setup (a ``P``
that is not positive semi-definite, among others) raises :class:`~solvers.errors.SolverError`
with OSQP's name of the error.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

from solvers.base import QPBackend, Status, try_settings
from solvers.errors import SolverError

__all__ = ["OSQPBackend", "osqp_setting_names"]

_S = osqp.SolverStatus
_SOLVED = int(_S.OSQP_SOLVED)
_ERRORS = osqp.ext_builtin.osqp_error_type  # OSQP's setup error codes
# Settings OSQP's Python interface takes besides the attributes of its settings struct.
_EXTRA = {"solver_type", "cg_preconditioner"}


@functools.cache
def osqp_setting_names() -> frozenset[str]:
    """The names of OSQP's settings (those of its settings struct, and ``solver_type``,
    ``cg_preconditioner``), for the back ends that pass settings through to OSQP."""
    fields = osqp.OSQP().ext.OSQPSettings.__dict__
    return frozenset(k for k in fields if not k.startswith("_")) | _EXTRA


def check_osqp_values(backend: str, native: dict[str, Any]) -> None:
    """Try the values of ``native`` on a scratch OSQP settings struct (see
    :func:`~solvers.base.try_settings`); the two non-struct settings are left to OSQP."""
    ext = osqp.OSQP().ext
    scratch = ext.OSQPSettings()
    ext.osqp_set_default_settings(scratch)
    try_settings(backend, scratch, {k: v for k, v in native.items() if k not in _EXTRA})


class OSQPBackend(QPBackend):
    """Direct OSQP. Defaults: ``eps_abs = eps_rel = 1e-5``, polishing on, 20000 iterations
    (exact slack penalties make ADMM slow); ``time_limit`` is OSQP's own."""

    name = "osqp"
    holds_dense = False
    takes_primal_warm_start = True
    STATUS_MAP = {
        int(_S.OSQP_SOLVED): Status.SOLVED,
        int(_S.OSQP_SOLVED_INACCURATE): Status.SOLVED_INACCURATE,
        int(_S.OSQP_PRIMAL_INFEASIBLE): Status.INFEASIBLE,
        int(_S.OSQP_PRIMAL_INFEASIBLE_INACCURATE): Status.INFEASIBLE,
        int(_S.OSQP_DUAL_INFEASIBLE): Status.UNBOUNDED,
        int(_S.OSQP_DUAL_INFEASIBLE_INACCURATE): Status.UNBOUNDED,
        int(_S.OSQP_MAX_ITER_REACHED): Status.MAX_ITER,
        int(_S.OSQP_TIME_LIMIT_REACHED): Status.TIME_LIMIT,
    }
    generic_names = (("eps_abs", "eps_rel"), "max_iter", "time_limit")
    native_settings = staticmethod(osqp_setting_names)

    def _check_values(self, native):
        check_osqp_values(self.name, native)

    def _setup(self, P, q, A, l, u, lb, ub):
        self._boxed = np.flatnonzero((lb > -1e30) | (ub < 1e30))
        identity = sp.identity(self.n, format="csc")
        self._A = sp.vstack([sp.csc_matrix(A), identity[self._boxed]], format="csc")
        self._l = np.concatenate([l, lb[self._boxed]])
        self._u = np.concatenate([u, ub[self._boxed]])
        settings = dict(verbose=False, eps_abs=1e-5, eps_rel=1e-5, polishing=True,
                        warm_starting=True, max_iter=20000)
        settings.update(self._translated())
        self._polishing = bool(settings["polishing"])
        self._solver = osqp.OSQP()
        try:
            self._solver.setup(sp.triu(sp.csc_matrix(P), format="csc"), q, self._A, self._l,
                               self._u, **settings)
        except osqp.OSQPException as exc:
            code = exc.args[0] if exc.args else None
            names = {int(e): name for name, e in _ERRORS.__members__.items()}
            raise SolverError(f"{self.name}: setup failed, {names.get(code, code)}") from exc

    def _update(self, q, l, u, lb, ub):
        bounds = {}
        if not (l is u is lb is ub is None):  # all of them afresh from the kept bounds
            kept, boxed = self._kept, self._boxed
            np.concatenate([kept["l"], kept["lb"][boxed]], out=self._l)
            np.concatenate([kept["u"], kept["ub"][boxed]], out=self._u)
            bounds = {"l": self._l, "u": self._u}
        self._solver.update(**({"q": q} if q is not None else {}), **bounds)

    def warm_start(self, x: np.ndarray | None = None, y: np.ndarray | None = None) -> None:
        if y is not None and len(y) == self.m:  # duals of the simple bounds are unknown: zero
            y = np.concatenate([y, np.zeros(len(self._boxed))])
        self._solver.warm_start(x=x, y=y)

    def _solve(self):
        res = self._solver.solve(raise_error=False)
        status = int(res.info.status_val)
        if status == _SOLVED and res.info.status_polish < 0 and self._polishing:
            # a failed polish leaves the ADMM iterate, "solved" only at OSQP's tolerance
            # relative to the largest of |P x|, |q|, |A'y|, which can be far off on the
            # lander's soft state box (exact penalty, weight 1e3; docs/mpc.md)
            status = int(_S.OSQP_SOLVED_INACCURATE)
        return res.x, status, res.info.iter
