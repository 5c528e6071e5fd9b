"""Exceptions of the QP back ends (independent of mpc_koopman, which sits above this layer)."""

__all__ = ["SolverException", "SolverNotFound", "SolverError", "SettingError"]


class SolverException(Exception):
    """Base class of every error raised by :mod:`solvers`."""


class SolverNotFound(SolverException, LookupError):
    """A back end name is unknown, or its package is not installed.

    The message lists the back ends that are installed and says how to install the one
    asked for.
    """


class SolverError(SolverException, RuntimeError):
    """A back end was used wrongly (solve before setup, sizes changed) or crashed."""


class SettingError(SolverException, ValueError):
    """A back end setting is unknown to the solver, or has a value outside its domain.

    Raised when the back end is constructed, before any work; the one-line message names the
    back end and the setting, and lists the settings the solver knows.
    """
