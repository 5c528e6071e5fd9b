"""Names of the back ends, which of them are installed, and construction by name.

Availability is decided by ``importlib.util.find_spec`` on the packages a back end needs,
so listing imports no solver. Only the ``qpsolvers:<name>`` entries need qpsolvers itself
imported (to ask it which solvers it found); that happens on the first call of
:func:`available`, never at import of :mod:`solvers`.
"""

import difflib
import importlib
import importlib.util

from solvers.errors import SolverNotFound

__all__ = ["available", "get", "BACKENDS"]

# name -> (module, class, packages needed, constructor arguments, how to install)
BACKENDS = {
    "cvxpy-osqp": ("cvxpy_backend", "CvxpyBackend", ("cvxpy", "osqp"), {"solver": "OSQP"},
                   "pip install cvxpy osqp"),
    "cvxpy-clarabel": ("cvxpy_backend", "CvxpyBackend", ("cvxpy", "clarabel"),
                       {"solver": "CLARABEL"}, "pip install cvxpy clarabel"),
    "osqp": ("osqp_backend", "OSQPBackend", ("osqp",), {}, "pip install osqp"),
    "daqp": ("daqp_backend", "DAQPBackend", ("daqp",), {}, "pip install daqp"),
    "proxqp": ("proxqp_backend", "ProxQPBackend", ("proxsuite",), {}, "pip install proxsuite"),
    "piqp": ("piqp_backend", "PIQPBackend", ("piqp",), {}, "pip install piqp"),
}
QPSOLVERS_PREFIX = "qpsolvers:"


def _installed(packages):
    return all(importlib.util.find_spec(p) is not None for p in packages)


def _qpsolvers_names():
    if importlib.util.find_spec("qpsolvers") is None:
        return []
    import qpsolvers

    return [QPSOLVERS_PREFIX + s for s in sorted(qpsolvers.available_solvers)]


def available():
    """Names of the back ends whose packages are installed.

    Returns
    -------
    list of str
        The fixed back ends first (``"cvxpy-osqp"``, ``"cvxpy-clarabel"``, ``"osqp"``,
        ``"daqp"``, ``"proxqp"``, ``"piqp"``), then ``"qpsolvers:<name>"`` for every solver
        qpsolvers finds.
    """
    return [n for n, spec in BACKENDS.items() if _installed(spec[2])] + _qpsolvers_names()


def get(name, **settings):
    """A fresh, not yet set up back end.

    Parameters
    ----------
    name : str
        One of :func:`available`.
    **settings
        ``tol``, ``max_iter``, ``time_limit`` and native solver settings
        (see :class:`~solvers.base.QPBackend`).

    Returns
    -------
    QPBackend

    Raises
    ------
    SolverNotFound
        The name is unknown (the message suggests the closest) or its package is not
        installed (the message lists the installed back ends and says how to install it).
    SettingError
        A setting is unknown to the solver or has a value outside its domain (see
        :class:`~solvers.base.QPBackend`).
    """
    if not isinstance(name, str):
        raise TypeError(f"solver name must be a str, got {type(name).__name__}")
    names = available()
    if name not in names:
        if name in BACKENDS:
            hint = f"; install it with `{BACKENDS[name][4]}`"
        elif name.startswith(QPSOLVERS_PREFIX):
            hint = (f"; qpsolvers does not find {name[len(QPSOLVERS_PREFIX):]!r} (install "
                    "qpsolvers and that solver, e.g. `pip install qpsolvers[open_source_solvers]`)")
        else:
            close = difflib.get_close_matches(name.lower(), names, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise SolverNotFound(f"QP back end {name[:60]!r} is not available{hint}. "
                             f"Installed: {', '.join(names) or 'none'}")
    if name.startswith(QPSOLVERS_PREFIX):
        from solvers.qpsolvers_backend import QpsolversBackend

        return QpsolversBackend(name[len(QPSOLVERS_PREFIX):], **settings)
    module, cls, _, args, _ = BACKENDS[name]
    backend = getattr(importlib.import_module(f"{__package__}.{module}"), cls)
    return backend(**args, **settings)
