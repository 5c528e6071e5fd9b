"""Argument checks shared by the package: normalise once on entry, then check, then compute.

Messages name the argument and say what was expected and what was found, e.g.
``A must have shape (6, 6), got (6, 5)``.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Callable, Iterable
from typing import Any, TypeVar, overload

import numpy as np
from numpy.typing import ArrayLike

from mpc_koopman.core.errors import ArgumentError, DimensionError

__all__ = [
    "all_finite",
    "as_array",
    "as_vector",
    "check_scalar",
    "check_float",
    "check_symmetric_psd",
    "check_name",
    "check_box",
    "check_dead_zones",
    "check_unique",
    "NAME_PATTERN",
]

# A number whose type check_scalar hands back; any other value comes back as Any (a number
# once the check passes, of whatever numeric type it was given).
_Num = TypeVar("_Num", bound=float)


def all_finite(A: np.ndarray) -> bool:
    """True when every entry of the float array ``A`` is finite; False when one is not, or
    their sum overflows (callers then test each entry). A small array (one system's) is
    summed as Python floats, which costs less than a numpy call."""
    return math.isfinite(sum(A.ravel().tolist()) if A.size <= 16 else np.vdot(A, A))


def as_array(
    value: ArrayLike,
    name: str,
    *,
    ndim: int | None = None,
    shape: tuple[int | None, ...] | None = None,
    finite: bool = True,
) -> np.ndarray:
    """Return ``value`` as a float array after checking its dimension, shape and finiteness.

    Parameters
    ----------
    value : array_like
    name : str
        The argument's name, used in error messages.
    ndim : int, optional
        Required number of dimensions.
    shape : tuple of (int or None), optional
        Required shape; ``None`` entries match any length.
    finite : bool
        Reject NaN and inf.

    A complex array or number is refused (numpy would drop the imaginary part with only a
    ``ComplexWarning``), as is anything else numpy cannot read as floats.
    """
    if isinstance(value, (np.ndarray, np.complexfloating)) and value.dtype.kind == "c":
        raise ArgumentError(f"{name} must be real, got complex values ({value.dtype})")
    try:
        arr = np.asarray(value, dtype=float)
    except OverflowError as exc:  # a Python int beyond the float range
        raise ArgumentError(f"{name} must be finite, found a value beyond the float range") from exc
    except (TypeError, ValueError) as exc:
        raise ArgumentError(f"{name} must be a numeric array, got {type(value).__name__}") from exc
    if ndim is not None and arr.ndim != ndim:
        raise DimensionError(f"{name} must be {ndim}-dimensional, got shape {arr.shape}")
    if shape is not None:
        if arr.ndim != len(shape) or any(
            want is not None and want != got for want, got in zip(shape, arr.shape)
        ):
            want = str(tuple("n" if s is None else s for s in shape)).replace("'", "")
            raise DimensionError(f"{name} must have shape {want}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        where = f" at index {tuple(int(i) for i in bad)}" if arr.ndim else ""
        raise ArgumentError(f"{name} must be finite, found {arr[tuple(bad)]}{where}")
    return arr


def as_vector(
    value: ArrayLike, name: str, n: int | None = None, *, finite: bool = True
) -> np.ndarray:
    """Return a 1-D float array of length ``n``; a scalar is broadcast when ``n`` is given."""
    arr = as_array(value, name, finite=False)
    if arr.ndim == 0 and n is not None:
        arr = np.full(n, float(arr))
    return as_array(arr, name, shape=(n,), finite=finite)


def _show(value: object) -> str:
    """``value`` for a message, kept short: a huge integer by its size in bits, anything
    else cut to 40 characters (``str`` of an int of over 4300 digits raises in Python 3.11)."""
    if isinstance(value, numbers.Integral) and abs(int(value)) >= 10**20:
        return f"an integer of {int(value).bit_length()} bits"
    try:
        text = repr(value) if isinstance(value, str) else str(value)
    except ValueError:
        return f"a {type(value).__name__} too long to print"
    return text if len(text) <= 40 else text[:37] + "..."


@overload
def check_scalar(
    value: _Num,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_inclusive: bool = True,
    integer: bool = False,
) -> _Num: ...


@overload
def check_scalar(
    value: object,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_inclusive: bool = True,
    integer: bool = False,
) -> Any: ...


def check_scalar(
    value: object,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_inclusive: bool = True,
    integer: bool = False,
) -> Any:
    """Check a real (or integer) scalar against optional bounds and return it unchanged.

    Python and numpy numbers are accepted, ``bool`` is not. A real number must be finite as
    a float (so ``10**400`` is refused); an integer must fit in numpy's int64
    (``-2**63 <= value < 2**63``), so that arrays and ranges can hold it. Bounds are
    compared exactly. Every refusal is an :class:`~mpc_koopman.core.errors.ArgumentError` whose
    one line names ``name``.
    """
    kind = numbers.Integral if integer else numbers.Real
    number: Any = value  # a number once the next test passes; compared as one below
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, kind):
        raise ArgumentError(
            f"{name} must be {'an integer' if integer else 'a real number'}, "
            f"got {type(value).__name__}"
        )
    if integer:
        if not -(2**63) <= number < 2**63:
            raise ArgumentError(f"`{name} == {_show(value)}`, must fit in 64 bits (< 2**63)")
    else:
        try:
            finite = math.isfinite(number)
        except (OverflowError, TypeError, ValueError):  # an int or Fraction beyond the floats
            finite = False
        if not finite:
            raise ArgumentError(f"`{name} == {_show(value)}`, must be finite")
    if low is not None and (number < low or (not low_inclusive and number == low)):
        op = ">=" if low_inclusive else ">"
        raise ArgumentError(f"`{name} == {_show(value)}`, must be {op} {low}")
    if high is not None and number > high:
        raise ArgumentError(f"`{name} == {_show(value)}`, must be <= {high}")
    return value


def check_float(
    value: object,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_inclusive: bool = True,
) -> float:
    """:func:`check_scalar` for a quantity held as a float, returned as that float.

    The number must also be exactly a float: an integer the float rounds (``2**53 + 1``) is
    refused, so that a value read from a file is the value written there, not a neighbour.
    """
    number = check_scalar(value, name, low=low, high=high, low_inclusive=low_inclusive)
    as_float = float(number)
    # an integer compared as a Python int: numpy would compare an int64 as its float
    if (int(number) if isinstance(number, numbers.Integral) else number) != as_float:
        raise ArgumentError(
            f"`{name} == {_show(value)}`, must be exactly a float (it rounds to {as_float!r})"
        )
    return as_float


def check_dead_zones(
    dead_low: ArrayLike | None, dead_high: ArrayLike | None, nu: int | None = None
) -> tuple[np.ndarray, np.ndarray] | tuple[None, None]:
    """Return the actuator dead zones as float vectors (nu,), or ``(None, None)``.

    Parameters
    ----------
    dead_low, dead_high : array_like, (nu,), or None
        Per input, the closed interval ``[dead_low, dead_high]`` in which the actuator does
        nothing; ``-inf``/``inf`` are allowed (a one-sided zone), NaN is not. Both or neither.
        A scalar is refused: one entry per input, so a zone meant for another system is not
        broadcast silently.
    nu : int, optional
        The number of inputs, when known; both vectors must have that length.

    Raises
    ------
    ArgumentError
        One given without the other, a non-numeric or NaN entry, or ``dead_low > dead_high``.
    DimensionError
        Not vectors, lengths that differ from each other or from ``nu``.
    """
    if (dead_low is None) != (dead_high is None):
        raise ArgumentError("give both dead_low and dead_high, or neither")
    if dead_low is None or dead_high is None:  # both None, by the test above
        return None, None
    out = []
    for name, value in (("dead_low", dead_low), ("dead_high", dead_high)):
        arr = as_array(value, name, finite=False)
        if arr.ndim != 1:
            got = "a scalar" if arr.ndim == 0 else f"shape {arr.shape}"
            raise DimensionError(f"{name} must be a vector (nu,), one entry per input, got {got}")
        if np.isnan(arr).any():
            raise ArgumentError(f"{name} must not contain NaN, got {arr}")
        out.append(arr)
    low, high = out
    want = len(low) if nu is None else nu
    for name, arr in (("dead_low", low), ("dead_high", high)):
        if len(arr) != want:
            what = f"one per input, nu = {nu}" if nu is not None else "as many as dead_low"
            raise DimensionError(f"{name} must have {want} entries ({what}), got {len(arr)}")
    if np.any(low > high):
        raise ArgumentError(f"dead_low must be <= dead_high, got {low} and {high}")
    return low, high


def check_symmetric_psd(
    M: np.ndarray, name: str, *, definite: bool = False, tol: float = 1e-10
) -> np.ndarray:
    """Check that square ``M`` is symmetric positive semi-definite (definite on request)."""
    if not np.allclose(M, M.T, atol=tol * max(1.0, np.abs(M).max())):
        raise ArgumentError(f"{name} must be symmetric")
    eig_min = float(np.linalg.eigvalsh(M).min())
    scale = max(1.0, float(np.abs(M).max()))
    if definite and eig_min <= tol * scale:
        raise ArgumentError(f"{name} must be positive definite, smallest eigenvalue {eig_min:.3g}")
    if not definite and eig_min < -tol * scale:
        raise ArgumentError(
            f"{name} must be positive semi-definite, smallest eigenvalue {eig_min:.3g}"
        )
    return M


#: What a name that becomes part of a path may look like (participant IDs, paradigms, phases):
#: a letter or digit, then letters, digits, '_' or '-', at most 64 characters. No separators,
#: no dots (so no '..'), nothing a shell or a file system treats specially.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")


def check_name(value: object, name: str) -> str:
    """Return ``value`` if it is a string that is safe as one path component, else raise.

    A name that becomes part of a file path (a participant ID in ``trials/<ID>/``, a log file
    ``logs/<ID>.log``) must not be able to leave the folder it is joined to: ``../x``, ``/x``,
    ``a/b`` and ``..`` are refused, as is anything outside :data:`NAME_PATTERN`.
    """
    if not isinstance(value, str):
        raise ArgumentError(f"{name} must be a string, got {type(value).__name__}")
    if not NAME_PATTERN.fullmatch(value):
        raise ArgumentError(
            f"{name} {value!r} is not a safe name: use 1-64 letters, digits, '_' or '-', "
            "starting with a letter or digit"
        )
    return value


def check_box(
    low: ArrayLike, high: ArrayLike, name: str, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds ``{name}_min``, ``{name}_max`` as float vectors (n,) each.

    A scalar is broadcast. ``-inf`` in the lower and ``inf`` in the upper bound mean "no
    bound" on that entry; NaN, ``inf`` in the lower or ``-inf`` in the upper bound are
    refused, and so is ``low > high``.

    Raises
    ------
    DimensionError
        A bound of another length than ``n``.
    ArgumentError
        A refused entry (the message names the bound).
    """
    lo = as_vector(low, f"{name}_min", n, finite=False)
    hi = as_vector(high, f"{name}_max", n, finite=False)
    for arr, which, wrong in ((lo, "min", np.inf), (hi, "max", -np.inf)):
        if np.isnan(arr).any() or (arr == wrong).any():
            raise ArgumentError(f"{name}_{which} must not hold NaN or {wrong} (use "
                                f"{-wrong} for no bound), got {arr}")
    if np.any(lo > hi):
        raise ArgumentError(f"{name}_min must be <= {name}_max, got {lo} and {hi}")
    return lo, hi


def check_unique(values: Iterable[Any], option: str,
                 key: Callable[[Any], Any] = lambda value: value) -> None:
    """Refuse a repeat among ``values`` of the option ``option`` (``--horizons 10,10``, ``--gate
    half-plane --gate HALF-PLANE``, a sweep's grid axis): a repeat would run or count the same
    work twice.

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
