"""Reading the participant program's input files (input scripts, input configs).

The files are read by :func:`mpc_koopman.core.io.read_document` (re-exported here), the one
reader of the user's JSON and TOML files.

Whatever is wrong with such a file, it is refused with one
:class:`~mpc_koopman.core.errors.ArgumentError` line that starts with the file's path, names the
field (``per_trial[3].value``) and says what was expected.
"""

from __future__ import annotations

import math
import numbers
import reprlib
from collections.abc import Collection
from typing import Any, NoReturn

import pygame

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.io import read_document

__all__ = ["read_document", "Fields"]

_SHOW = reprlib.Repr()  # (keyword arguments need Python 3.12)
_SHOW.maxstring, _SHOW.maxother, _SHOW.maxlist, _SHOW.maxdict = 40, 40, 4, 4


class Fields:
    """Checks of a document's fields; every failure raises ``"<source>: <where>: ..."``.

    Parameters
    ----------
    source : str
        The file's path (or another name of where the document came from).
    """

    def __init__(self, source: object) -> None:
        self.source = str(source)

    def fail(self, where: str, message: str) -> NoReturn:
        """Raise the ArgumentError ``"<source>: <where> <message>"``."""
        raise ArgumentError(f"{self.source}: {where} {message}")

    @staticmethod
    def show(value: object) -> str:
        """A short one-line repr of ``value`` for a message."""
        return _SHOW.repr(value)

    def table(self, value: object, where: str, allowed: Collection[str] | None,
              required: Collection[str] = (), kind: str = "table") -> dict[str, Any]:
        """``value`` if it is a dict whose keys are among ``allowed`` (None: any) and hold
        ``required``; ``kind`` names it in the messages (``"binding"``: "is a bad binding")."""
        if not isinstance(value, dict):
            self.fail(where, f"must be an object ({kind}), got {type(value).__name__}")
        if allowed is not None:
            unknown = [k for k in value if k not in allowed]
            if unknown:
                self.fail(
                    where,
                    f"is a bad {kind}: unknown field {self.show(unknown[0])} "
                    f"(fields: {', '.join(allowed)})",
                )
        missing = [k for k in required if k not in value]
        if missing:
            self.fail(where, f"is a bad {kind}: it needs the field {missing[0]!r}")
        return value

    def array(self, value: object, where: str) -> list[Any]:
        """``value`` if it is a list."""
        if not isinstance(value, list):
            self.fail(where, f"must be a list, got {type(value).__name__}")
        return value

    def integer(self, value: object, where: str, low: int = 0) -> int:
        """``value`` if it is an integer (not a bool) >= ``low``."""
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            self.fail(where, f"must be an integer >= {low}, got {self.show(value)}")
        return value

    def real(self, value: object, where: str, low: float, high: float, *,
             high_open: bool = False) -> float:
        """``value`` as a float if it is a finite real number (not a bool) in
        ``[low, high]`` (``[low, high)`` with ``high_open``)."""
        number: Any = value  # a number once its type is checked; compared as one below
        ok = (
            isinstance(value, numbers.Real)
            and not isinstance(value, bool)
            and math.isfinite(number)
            and low <= number
            and (number < high if high_open else number <= high)
        )
        if not ok:
            close = ")" if high_open else "]"
            self.fail(
                where, f"must be a number in [{low:g}, {high:g}{close}, got {self.show(value)}"
            )
        return float(number)

    def boolean(self, value: object, where: str) -> bool:
        """``value`` if it is true or false."""
        if not isinstance(value, bool):
            self.fail(where, f"must be true or false, got {self.show(value)}")
        return value

    def key_name(self, value: object, where: str) -> str:
        """``value`` if it is a pygame key name (``pygame.key.name``, e.g. ``"up"``)."""
        if not isinstance(value, str):
            self.fail(where, f"must be a key name (a string), got {self.show(value)}")
        try:
            pygame.key.key_code(value)
        except ValueError:
            self.fail(
                where,
                f"is not a pygame key name: {self.show(value)} (such as 'up', "
                "'w', 'space', 'left shift')",
            )
        return value
