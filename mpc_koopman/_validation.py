"""Argument checks shared by the package: normalise once on entry, then check, then compute.

Messages name the argument and say what was expected and what was found, e.g.
``A must have shape (6, 6), got (6, 5)``.
"""

import numbers
import re

import numpy as np

from .errors import ArgumentError, DimensionError


def as_array(value, name, *, ndim=None, shape=None, finite=True):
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
    """
    try:
        arr = np.asarray(value, dtype=float)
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


def as_vector(value, name, n=None, *, finite=True):
    """Return a 1-D float array of length ``n``; a scalar is broadcast when ``n`` is given."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0 and n is not None:
        arr = np.full(n, float(arr))
    return as_array(arr, name, shape=(n,), finite=finite)


def check_scalar(value, name, *, low=None, high=None, low_inclusive=True, integer=False):
    """Check a real (or integer) scalar against optional bounds and return it."""
    kind = numbers.Integral if integer else numbers.Real
    if isinstance(value, bool) or not isinstance(value, kind):
        raise ArgumentError(
            f"{name} must be {'an integer' if integer else 'a real number'}, "
            f"got {type(value).__name__}"
        )
    if not np.isfinite(value):
        raise ArgumentError(f"`{name} == {value}`, must be finite")
    if low is not None and (value < low or (not low_inclusive and value == low)):
        op = ">=" if low_inclusive else ">"
        raise ArgumentError(f"`{name} == {value}`, must be {op} {low}")
    if high is not None and value > high:
        raise ArgumentError(f"`{name} == {value}`, must be <= {high}")
    return value


def check_symmetric_psd(M, name, *, definite=False, tol=1e-10):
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


def check_name(value, name):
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
