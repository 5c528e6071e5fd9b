"""Exceptions of the QP back ends (independent of mpc_koopman, which sits above this layer)."""

__all__ = ["SolverException", "SolverNotFound", "SolverError"]


class SolverException(Exception):
    """Base class of every error raised by :mod:`solvers`."""


class SolverNotFound(SolverException, LookupError):
    """A back end name is unknown, or its package is not installed.

    The message lists the back ends that are installed and says how to install the one
    asked for.
    """


class SolverError(SolverException, RuntimeError):
    """A back end was used wrongly (solve before setup, sizes changed) or crashed."""
