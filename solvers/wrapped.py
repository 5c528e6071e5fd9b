"""The native settings a solver takes when it is reached through a wrapper (cvxpy or
qpsolvers) rather than through its own back end: the wrappers pass them on by keyword, so
their names come from the solver package (its signature or settings object), asked once."""

import functools
import inspect
import re

from solvers.base import public_attributes

__all__ = ["setting_names"]


@functools.cache
def setting_names(solver):
    """The native settings ``solver`` takes through qpsolvers or cvxpy (and their ``verbose``),
    or None when the solver cannot list them (SCS, and solvers this module does not know)."""
    if solver == "osqp":
        from solvers.osqp_backend import osqp_setting_names

        names = osqp_setting_names()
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
