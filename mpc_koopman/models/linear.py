"""The affine discrete-time model x(t+1) = A x(t) + B u(t) + c, and its file format.

File format (``.npz``, version 1)
---------------------------------
A NumPy ``.npz`` archive (no pickles) holding

``A`` (nx, nx), ``B`` (nx, nu), ``c`` (nx,)
    The model's arrays: floating point (float64 as written), finite.
``meta``
    A 0-d unicode array holding a JSON object: ``format`` (always
    ``"mpc-koopman/linear-model"``), ``version`` (the integer 1), ``nx`` and ``nu`` (integers),
    ``dt`` (seconds per step, finite, > 0, exactly a float: ``2**53 + 1`` is refused) and,
    optional on reading, ``basis`` (the basis spec the model was learned with, a string or
    null), ``data_digest`` (SHA-256 of the training episodes, a string or null) and ``extra``
    (a JSON object, free-form); no other keys.

The file is written atomically. :meth:`LinearModel.load` refuses anything else (another format
or version, a damaged or truncated archive, missing or extra entries, non-float or non-finite
arrays, shapes that disagree with ``nx``/``nu``, fields of the wrong type) with a
:class:`~mpc_koopman.core.errors.ModelFileError` whose message starts with the file's path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mpc_koopman.core.errors import ArgumentError, DimensionError, ModelFileError
from mpc_koopman.core.io import StrPath, atomic_path, json_text, read_archive
from mpc_koopman.core.validation import as_array, check_float

__all__ = ["LinearModel", "FORMAT", "FORMAT_VERSION"]

FORMAT = "mpc-koopman/linear-model"
FORMAT_VERSION = 1
#: The metadata keys besides ``format`` and ``version``: required, and optional on reading.
_META, _OPTIONAL = ("nx", "nu", "dt"), ("basis", "data_digest", "extra")

class _NoExtra:
    """The default of ``extra``, told apart from an explicit ``None`` (refused): each model
    then gets a fresh empty dict of its own (shown as one in signatures)."""

    def __repr__(self) -> str:
        return "{}"


_NO_EXTRA: Any = _NoExtra()


@dataclass(init=False, eq=False)
class LinearModel:
    """x(t+1) = A x(t) + B u(t) + c with a sample time ``dt``.

    Parameters
    ----------
    A : array_like, (nx, nx)
    B : array_like, (nx, nu)
    c : array_like, (nx,), optional
        Affine term (gravity, for the lander). Zero by default.
    dt : float
        Sample time in seconds.
    basis : str, optional
        Spec of the basis the model was learned with (metadata only).
    data_digest : str, optional
        Digest of the training data (metadata only).
    extra : dict
        Free-form JSON-serialisable metadata.

    Raises
    ------
    DimensionError, ArgumentError
        Shapes that disagree, non-finite arrays, ``dt`` not finite and > 0, ``basis`` or
        ``data_digest`` neither a string nor None, ``extra`` not a dict.
    """

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    dt: float
    basis: str | None
    data_digest: str | None
    extra: dict[str, Any]

    def __init__(
        self,
        A: ArrayLike,
        B: ArrayLike,
        c: ArrayLike | None = None,
        dt: float = 1.0,
        basis: str | None = None,
        data_digest: str | None = None,
        extra: dict[str, Any] = _NO_EXTRA,
    ) -> None:
        A = as_array(A, "A", ndim=2)
        nx = A.shape[0]
        self.A = as_array(A, "A", shape=(nx, nx))
        self.B = as_array(B, "B", ndim=2)
        if self.B.shape[0] != nx:
            raise DimensionError(f"B must have shape ({nx}, nu), got {self.B.shape}")
        self.c = np.zeros(nx) if c is None else as_array(np.ravel(c), "c", shape=(nx,))
        self.dt = check_float(dt, "dt", low=0.0, low_inclusive=False)
        for name, value in (("basis", basis), ("data_digest", data_digest)):
            if value is not None and not isinstance(value, str):
                raise ArgumentError(f"{name} must be a string or None, got {type(value).__name__}")
        self.basis, self.data_digest = basis, data_digest
        extra = {} if extra is _NO_EXTRA else extra
        if not isinstance(extra, dict):
            raise ArgumentError(f"extra must be a dict, got {type(extra).__name__}")
        json_text(extra, "extra")
        self.extra = extra

    @property
    def nx(self) -> int:
        """Number of states."""
        n: int = self.A.shape[0]
        return n

    @property
    def nu(self) -> int:
        """Number of inputs."""
        n: int = self.B.shape[1]
        return n

    def step(self, x: ArrayLike, u: ArrayLike) -> np.ndarray:
        """One step: A x + B u + c. ``x`` (nx,) or (n, nx); ``u`` (nu,) or (n, nu)."""
        result: np.ndarray = np.asarray(x) @ self.A.T + np.asarray(u) @ self.B.T + self.c
        return result

    def steady_input(self, x_ref: ArrayLike) -> np.ndarray:
        """The input that holds ``x_ref`` still, in the least-squares sense.

        Solves B u = (I - A) x_ref - c. For the lander the velocity rows ask for the thrust
        that cancels gravity (carried by ``c``); rows the input cannot reach are matched as
        well as possible.

        Parameters
        ----------
        x_ref : array_like, (nx,)

        Returns
        -------
        u_ss : ndarray, (nu,)
        """
        x = as_array(x_ref, "x_ref", shape=(self.nx,))
        rhs = x - self.A @ x - self.c
        result: np.ndarray = np.linalg.lstsq(self.B, rhs, rcond=None)[0]
        return result

    # ---- file format -------------------------------------------------------------------
    def save(self, path: StrPath) -> StrPath:
        """Write the model to ``path`` (``.npz``, format version 1) atomically.

        Raises
        ------
        ArgumentError
            ``extra`` (which may have changed since construction) is not JSON-serialisable;
            nothing is written.
        """
        meta: dict[str, Any] = {"format": FORMAT, "version": FORMAT_VERSION}
        meta.update({k: getattr(self, k) for k in (*_META, *_OPTIONAL)})
        text = json_text(meta, "the model's metadata")
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, A=self.A, B=self.B, c=self.c, meta=np.array(text))
        return path

    @classmethod
    def load(cls, path: StrPath) -> LinearModel:
        """Read a model written by :meth:`save`.

        Raises
        ------
        ModelFileError
            The file is not a model archive, is damaged or truncated, has another format
            version, or holds a field that is not as the file format states (see the module's
            docstring); the message starts with ``path``.
        FileNotFoundError
            No file at ``path``.
        """
        arrays, meta = read_archive(path, FORMAT, FORMAT_VERSION, ("A", "B", "c"), _META,
                                    "model file", optional=_OPTIONAL)
        nx, nu = meta["nx"], meta["nu"]
        if type(nx) is not int or type(nu) is not int:  # not bool: (True, True) == (1, 1)
            raise ModelFileError(f"{path}: nx and nu must be integers, got {nx!r} and {nu!r}")
        for name, want in (("A", (nx, nx)), ("B", (nx, nu)), ("c", (nx,))):
            if arrays[name].shape != want:
                raise ModelFileError(
                    f"{path}: {name} has shape {arrays[name].shape}, metadata says {want}"
                )
        try:  # an optional key not in the file takes the field's default
            return cls(arrays["A"], arrays["B"], arrays["c"],
                       **{k: v for k, v in meta.items() if k in ("dt", *_OPTIONAL)})
        except (ArgumentError, DimensionError) as exc:
            raise ModelFileError(f"{path}: {exc}") from exc
