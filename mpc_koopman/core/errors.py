"""Exceptions of mpc-koopman.

Every exception derives from :class:`MPCKoopmanError` and, where it makes sense, from the
builtin a caller would catch anyway (``ValueError`` for bad values and shapes, ``TypeError``
for wrong kinds of argument), so ``except ValueError`` keeps working.
"""

import numpy as np

__all__ = [
    "MPCKoopmanError",
    "DimensionError",
    "ArgumentError",
    "NotFittedError",
    "RankDeficiencyWarning",
    "NotStabilizableError",
    "NumericalError",
    "NUMERICAL_ERRORS",
    "RiccatiError",
    "ModelFileError",
    "UnknownNameError",
]


class MPCKoopmanError(Exception):
    """Base class of every error raised by mpc-koopman."""


class DimensionError(MPCKoopmanError, ValueError):
    """An array has the wrong shape; the message names the argument, expected and found."""


class ArgumentError(MPCKoopmanError, ValueError):
    """An argument has a value outside its domain (negative ridge, NaN in data, ...)."""


class NotFittedError(MPCKoopmanError, AttributeError):
    """A learned quantity was asked for before ``fit`` ran."""


class RankDeficiencyWarning(UserWarning):
    """The lifted data do not span the basis; the least-squares solution is not unique."""


class NotStabilizableError(MPCKoopmanError, ValueError):
    """(A, B) has an unstable mode that the input cannot reach: no stabilising LQR exists."""


class NumericalError(MPCKoopmanError, ArithmeticError):
    """A computation failed on valid input: a model's prediction leaves the float range, a
    factorisation or an equation has no solution. The message says what and where."""


class RiccatiError(NumericalError):
    """The discrete algebraic Riccati equation could not be solved."""


#: What a numerical failure raises, and all that a fallback catches: ``ArithmeticError``
#: (:class:`NumericalError`, ``OverflowError``, ``FloatingPointError``...) and numpy's
#: ``LinAlgError``; never a programming error (``TypeError``, ``RuntimeError``...).
NUMERICAL_ERRORS = (ArithmeticError, np.linalg.LinAlgError)


class ModelFileError(MPCKoopmanError, ValueError):
    """A model file is truncated, of another format version, or holds inconsistent shapes."""


class UnknownNameError(MPCKoopmanError, KeyError):
    """A registry lookup (basis, gate, ...) used a name that is not registered."""

    def __str__(self) -> str:  # KeyError quotes its argument; show the message as written
        return str(self.args[0]) if self.args else ""
