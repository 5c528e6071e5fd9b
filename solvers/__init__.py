"""QP back ends behind one small interface; this layer knows nothing of Koopman or scenarios.

>>> import solvers
>>> "daqp" in solvers.available()
True
>>> qp = solvers.get("daqp")          # doctest: +SKIP
>>> qp.setup(P, q, A, l, u, lb, ub)   # doctest: +SKIP
>>> qp.update(q=q_new); res = qp.solve()  # doctest: +SKIP

See :mod:`solvers.base` for the problem form and the interface, :mod:`solvers.registry`
for the names.
"""

from solvers.base import INF, QPBackend, QPResult, Status
from solvers.errors import (
    NonFiniteDataError,
    SettingError,
    SolverError,
    SolverException,
    SolverNotFound,
    SolverUsageError,
)
from solvers.registry import available, get, require

__all__ = ["available", "get", "require", "QPBackend", "QPResult", "Status", "INF",
           "SolverException", "SolverNotFound", "SolverError", "SolverUsageError",
           "NonFiniteDataError", "SettingError"]
