"""What a solver reached through a wrapper (cvxpy or qpsolvers) rather than through its own
back end calls its settings: the wrappers pass them on by keyword, so their names come from
the solver package (its signature or settings object), asked once, and, for the generic
settings, from the solver's back end where it has one (:attr:`~solvers.base.QPBackend.
generic_names`)."""

from __future__ import annotations

import functools
import importlib
import inspect
import re

from solvers.base import GenericNames, public_attributes

__all__ = ["generic_names", "setting_names"]

# The solvers a wrapper reaches that have a back end of their own here: the back end's
# module and class, which name the solver's generic settings (imported only when asked: the
# module imports its solver, which the wrapper then runs anyway).
_OWN_BACKEND = {
    "osqp": ("solvers.osqp_backend", "OSQPBackend"),
    "daqp": ("solvers.daqp_backend", "DAQPBackend"),
    "proxqp": ("solvers.proxqp_backend", "ProxQPBackend"),
    "piqp": ("solvers.piqp_backend", "PIQPBackend"),
}
# The names of the generic settings of the wrapped solvers with no back end of their own:
# (the settings ``tol`` sets, the iteration cap, the time limit or None).
_WRAPPED_ONLY: dict[str, GenericNames] = {
    "scs": (("eps_abs", "eps_rel"), "max_iters", "time_limit_secs"),
    "clarabel": (("tol_gap_abs", "tol_gap_rel", "tol_feas"), "max_iter", "time_limit"),
    "highs": (("primal_feasibility_tolerance", "dual_feasibility_tolerance"),
              "qp_iteration_limit", "time_limit"),
}


@functools.cache
def generic_names(solver: str) -> GenericNames | None:
    """``solver``'s own names of ``tol``, ``max_iter`` and ``time_limit`` (as
    :attr:`~solvers.base.QPBackend.generic_names`: the settings ``tol`` sets, the iteration
    cap, the time limit or None), or None when no translation is known for it.

    Parameters
    ----------
    solver : str
        The wrapped solver's name in lower case (``"osqp"``, ``"scs"``, ...).
    """
    if solver in _OWN_BACKEND:
        module, cls = _OWN_BACKEND[solver]
        names: GenericNames = getattr(importlib.import_module(module), cls).generic_names
        return names
    return _WRAPPED_ONLY.get(solver)


@functools.cache
def setting_names(solver: str) -> frozenset[str] | None:
    """The native settings ``solver`` takes through qpsolvers or cvxpy (and their ``verbose``),
    or None when the solver cannot list them (SCS, and solvers this module does not know)."""
    if solver == "osqp":
        from solvers.osqp_backend import osqp_setting_names

        names: set[str] | frozenset[str] = osqp_setting_names()
    elif solver == "daqp":
        import daqp

        taken = {"H", "f", "A", "bupper", "blower", "sense", "primal_start"}
        names = set(inspect.signature(daqp.solve).parameters) - taken
    elif solver == "piqp":
        from solvers.piqp_backend import piqp_setting_names

        names = piqp_setting_names() | {"backend"}
    elif solver == "proxqp":
        import proxsuite

        # the keywords of proxsuite's one-shot solve, as its signature in the docstring says
        doc = proxsuite.proxqp.dense.solve.__doc__
        names = set(re.findall(r"(\w+): [^=,]+ = ", doc)) - {"x", "y", "z"} | {"backend"}
    elif solver == "clarabel":
        import clarabel

        names = public_attributes(clarabel.DefaultSettings())
    elif solver == "highs":
        import highspy

        names = public_attributes(highspy.HighsOptions())
    else:
        return None
    return frozenset(names) | {"verbose"}
