"""Exceptions of the QP back ends (independent of mpc_koopman, which sits above this layer).

A back end used wrongly raises a :class:`SolverUsageError` (a ``ValueError``: a programming
error or bad data, never caught by a failure policy); a solver that fails where it cannot
report a status raises a :class:`SolverError` (a ``RuntimeError``).
"""

__all__ = ["SolverException", "SolverNotFound", "SolverError", "SolverUsageError",
           "NonFiniteDataError", "SettingError"]


class SolverException(Exception):
    """Base class of every error raised by :mod:`solvers`."""


class SolverNotFound(SolverException, LookupError):
    """A back end name is unknown, or its package is not installed (the message lists the
    installed back ends and says how to install the one asked for)."""


class SolverError(SolverException, RuntimeError):
    """The solver failed where it cannot report a status: at setup (OSQP refuses a problem
    whose KKT matrix it cannot factorise, e.g. a ``P`` that is not positive semi-definite)."""


class SolverUsageError(SolverException, ValueError):
    """A back end was used wrongly: shapes that disagree, bounds crossed at setup, a call
    (``update``, ``solve``, ``reset``, ``spawn``) before ``setup``."""


class NonFiniteDataError(SolverUsageError):
    """Problem data handed to a back end hold NaN (or, for ``P``, ``A`` and ``q``, inf); the
    message names the back end and the argument."""


class SettingError(SolverException, ValueError):
    """A back end setting is unknown to the solver, or has a value outside its domain: raised
    when the back end is constructed, before any work; the one-line message names the back
    end and the setting, and lists the settings the solver knows."""
