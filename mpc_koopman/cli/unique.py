"""Refusing a value given twice on the command line (``--horizons 10,10``, ``--gate half-plane
--gate HALF-PLANE``): a repeat would run or count the same work twice."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from mpc_koopman.core.errors import ArgumentError

__all__ = ["check_unique"]


def check_unique(values: Iterable[Any], option: str,
                 key: Callable[[Any], Any] = lambda value: value) -> None:
    """Refuse a repeat among ``values`` of the option ``option``.

    Parameters
    ----------
    values : iterable
        The values as given (texts or parsed numbers), in order.
    option : str
        The option, as the message names it (``"--grid burst_rate"``).
    key : callable, optional
        What makes two values the same (default: the values themselves, compared with
        ``==``, so ``0`` and ``-0.0`` are one number); e.g. a gate's canonical spec.

    Raises
    ------
    ArgumentError
        One line naming the option and both spellings of the repeated value.
    """
    seen: dict[Any, Any] = {}
    for value in values:
        k = key(value)
        if k in seen:
            raise ArgumentError(f"{option}: {seen[k]!r} and {value!r} are the same value; "
                                "give each once")
        seen[k] = value
