"""Files of the toolkit: atomic writes, and the checked readers every file goes through.

Writes are atomic (a file is written whole or not at all) and the file gets the mode a plain
``open()`` would give it (0o666 less the process's umask).

Reads go through one checked reader per format: :func:`read_archive` for the ``.npz``
archives (models, trial records), :func:`read_json_object` for JSON files, :func:`read_document`
for the user's own input files (input scripts and configs, population TOML files). Any damage to a
file (truncation, flipped bits, another format, wrong types) raises
:class:`~mpc_koopman.core.errors.ModelFileError` whose one-line message starts with the file's path;
the caller's schema (:class:`~mpc_koopman.models.linear.LinearModel`,
:class:`~mpc_koopman.rollout.TrialRecord`) then checks the fields.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import re
import secrets
import struct
import tokenize
import tomllib
import zipfile
import zlib
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from mpc_koopman.core.errors import ArgumentError, ModelFileError

__all__ = [
    "atomic_path",
    "content_digest",
    "save_figure",
    "inside",
    "write_text_atomic",
    "write_bytes_atomic",
    "read_archive",
    "read_json_object",
    "read_document",
    "json_text",
    "StrPath",
]

#: A file path: a string or a path object (the type of the ``path`` arguments).
StrPath = str | os.PathLike[str]

#: What zipfile and numpy's ``.npy`` header parser raise on damaged bytes: a bad directory or
#: CRC, a truncated entry (EOFError), an encryption flag (RuntimeError), an unknown
#: compression method or "version needed" (NotImplementedError), a bad deflate stream, header
#: text that does not parse (ValueError, SyntaxError and TokenError from numpy's Python-2
#: header filter, TypeError for an unhashable key).
_DAMAGE = (
    zipfile.BadZipFile,
    zlib.error,
    struct.error,
    EOFError,
    OSError,
    ValueError,
    TypeError,
    RuntimeError,
    SyntaxError,
    tokenize.TokenError,
)

# JSON integers beyond 64 bits are refused on reading: the schemas hold integers as int64.
_INT_MIN, _INT_MAX = -(2**63), 2**63 - 1


def _parse_int(text: str) -> int:
    value = int(text)
    if not _INT_MIN <= value <= _INT_MAX:
        raise ValueError(f"integer {text[:30]}{'...' if len(text) > 30 else ''} exceeds 64 bits")
    return value


_DECODER = json.JSONDecoder(parse_int=_parse_int)

#: Deepest nesting of brackets a JSON or TOML text may have. The parsers recurse once per
#: level; near the interpreter's recursion limit a garbage collection that runs a finalizer
#: with a Python callback (pymunk's, freeing a body) fails inside it and leaves the C library
#: a dangling pointer, a crash later. Files here nest a few levels; deeper texts are refused
#: by a count, before any parser recurses.
MAX_NESTING = 100
_STRINGS = re.compile(r'"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'')
_BRACKETS = str.maketrans({"[": "\x01", "{": "\x01", "]": "\x02", "}": "\x02"})


def nesting(text: str) -> int:
    """The deepest nesting of ``[``/``{`` in ``text`` outside one-line string literals
    ("...", '...'), counted without recursion. Brackets in comments and multi-line strings
    count too: an over-count there only refuses a text no file of ours resembles."""
    marks = _STRINGS.sub("", text).translate(_BRACKETS).encode("latin-1", "ignore")
    arr = np.frombuffer(marks, dtype=np.uint8)
    steps = (arr == 1).astype(np.int64) - (arr == 2)
    return int(np.cumsum(steps).max(initial=0))


def json_text(value: object, name: str) -> str:
    """``value`` as JSON text, checked to be what this module's readers accept.

    Raises
    ------
    ArgumentError
        ``value`` is not JSON-serialisable or holds an integer beyond 64 bits (which the
        readers refuse); the message names ``name``.
    """
    try:
        text = json.dumps(value)
        _DECODER.decode(text)
    except (TypeError, ValueError, RecursionError) as exc:
        raise ArgumentError(f"{name} must be JSON-serialisable ({_reason(exc)})") from exc
    return text


def _reason(exc: BaseException) -> str:
    """``exc`` as a short single-line text, for a message."""
    text = " ".join(str(exc).split())
    if len(text) > 200:
        text = text[:200] + "..."
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def inside(root: StrPath, *parts: str) -> Path:
    """``root / parts...``, a path the toolkit writes to, checked to stay inside ``root``.

    The path is resolved as far as it exists (symlinked folders followed), so a subfolder
    that is a symlink to a folder elsewhere is refused before anything is written through it
    (a symlinked single file needs no check: atomic writes replace the link itself).

    Parameters
    ----------
    root : path
        The output folder (``--out``), which may itself be a symlink.
    *parts : str
        The folders (and file name) below ``root``.

    Raises
    ------
    ArgumentError
        The path resolves outside ``root``; the one-line message names both.
    """
    path = Path(root).joinpath(*parts)
    try:
        real_root, real = Path(root).resolve(), path.resolve()
    except (OSError, RuntimeError) as exc:  # a symlink loop (RuntimeError before 3.13)
        raise ArgumentError(f"{path}: cannot resolve the folder ({_reason(exc)})") from exc
    if real != real_root and real_root not in real.parents:
        raise ArgumentError(f"{path} resolves to {real}, outside the output folder {root} "
                            "(a symlinked folder?): the toolkit writes only inside it")
    return path


def _create_beside(path: Path) -> tuple[int, Path]:
    """Create a new, empty temporary file beside ``path``; returns (descriptor, its path).

    Not ``tempfile.mkstemp``: that creates mode 0o600, so the renamed file would be private.
    Opened with mode 0o666 the kernel applies the umask as it does for ``open()``, with no
    process-wide ``os.umask`` round trip. ``O_EXCL`` never opens an existing file or symlink.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.part"
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)  # O_BINARY: Windows
    return os.open(tmp, flags, 0o666), tmp


@contextmanager
def atomic_path(path: StrPath, durable: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.

    The temporary file lives in the same folder, so ``os.replace`` is a rename on one file
    system: a killed process leaves the old file or the new one, never a part. On an exception
    the temporary file is removed and ``path`` is left untouched. ``durable`` also flushes the
    data to disk before the rename (survives a power cut; costs about a millisecond).
    """
    fd, tmp = _create_beside(Path(path))
    os.close(fd)
    try:
        yield tmp
        if durable:
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def content_digest(path: StrPath) -> str:
    """A short SHA-256 of what ``path`` holds: a file's bytes, or a folder's files (their
    paths relative to it, in order, and their bytes), so a file edited in place or a dataset
    folder with a file changed is told apart from the one a study flew with."""
    path = Path(path)
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for f in files:
        h.update(str(f.relative_to(path) if path.is_dir() else f.name).encode() + b"\0")
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()[:16]


def save_figure(fig: Any, path: StrPath, dpi: int = 110) -> Path:
    """Save a matplotlib figure to ``path`` atomically (:func:`atomic_path`): a killed
    process leaves no half-written image, and a ``path`` that is a symlink is replaced, never
    written through (an image under ``--out`` stays under it). The format is the suffix's."""
    path = Path(path)
    with atomic_path(path, durable=False) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    return path


def write_text_atomic(path: StrPath, text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes_atomic(
    path: StrPath, data: bytes | bytearray | memoryview, durable: bool = True
) -> None:
    """Write ``data`` (bytes-like) to ``path`` atomically, as :func:`atomic_path` does but
    through the temporary file's own descriptor (one open fewer: a study writes hundreds)."""
    fd, tmp = _create_beside(Path(path))
    try:
        with open(fd, "wb") as fh:
            fh.write(data)
            if durable:
                fh.flush()
                os.fsync(fd)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _read_file(path: StrPath, what: str) -> bytes:
    """The bytes of ``path``; a directory or an unreadable file is a ModelFileError."""
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise
    except IsADirectoryError as exc:
        raise ModelFileError(f"{path}: is a directory, expected a {what}") from exc
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read the {what} ({_reason(exc)})") from exc


def _npy(data: bytes) -> np.ndarray:
    """The array in the bytes of one ``.npy`` entry (a writable copy).

    Checks that the data's length is exactly what the header declares before allocating, so a
    damaged shape can neither allocate a huge array nor read a short one.
    """
    buf = io.BytesIO(data)
    version = np.lib.format.read_magic(buf)
    if version == (1, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_1_0(buf)
    elif version == (2, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_2_0(buf)
    else:
        raise ValueError(f".npy version {version} (expected 1.0 or 2.0)")
    if dtype.hasobject:
        raise ValueError(f"dtype {dtype} holds Python objects (pickles are never read)")
    if any(n < 0 for n in shape):
        raise ValueError(f"negative shape {shape}")
    count = math.prod(shape)
    size = len(data) - buf.tell()
    if count * dtype.itemsize != size:
        raise ValueError(f"header says shape {shape} of {dtype}, the data hold {size} bytes")
    flat = np.frombuffer(data, dtype=dtype, count=count, offset=buf.tell())
    return flat.reshape(shape, order="F" if fortran else "C").copy()


def read_archive(
    path: StrPath,
    fmt: str,
    version: int,
    arrays: Iterable[str],
    meta_keys: Iterable[str],
    what: str,
    optional: Iterable[str] = (),
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read an ``.npz`` archive of float arrays plus a JSON ``meta`` entry, and check it.

    The archive must hold exactly the entries ``arrays`` and ``meta``, each a ``.npy`` whose
    CRC, header and length agree; the arrays must be of a floating-point dtype (shapes and
    values are the caller's schema); ``meta`` a 0-d string array holding a JSON object whose
    ``format`` is ``fmt``, whose ``version`` is the integer ``version`` (not ``true``, not
    ``1.0``), with every key of ``meta_keys`` and no key outside ``meta_keys`` and ``optional``.
    JSON integers beyond 64 bits are refused.

    Parameters
    ----------
    path : path
    fmt : str
    version : int
    arrays : iterable of str
        Names of the float arrays the archive holds (besides ``meta``).
    meta_keys, optional : iterable of str
        Keys the metadata must hold, and may hold, besides ``format`` and ``version``.
    what : str
        What the file is, for messages ("model file", "trial file").

    Returns
    -------
    arrays : dict of str to ndarray
        Writable arrays, in the archive's dtype.
    meta : dict

    Raises
    ------
    ModelFileError
        Anything of the above not so; the message starts with ``path`` and says what is wrong.
    FileNotFoundError
        No file at ``path``.
    """
    raw = _read_file(path, what)
    try:
        zf = zipfile.ZipFile(io.BytesIO(raw))
        names = zf.namelist()
    except _DAMAGE as exc:
        raise ModelFileError(f"{path}: not a readable {what} ({_reason(exc)})") from exc
    entries = [n[:-4] if n.endswith(".npy") else n for n in names]
    wanted = {*arrays, "meta"}
    missing = sorted(wanted - set(entries))
    if missing:
        raise ModelFileError(f"{path}: missing arrays {missing}")
    unknown = sorted(n for n in names if not n.endswith(".npy") or n[:-4] not in wanted)
    if unknown:
        raise ModelFileError(f"{path}: unexpected entries {unknown}")
    if len(names) != len(wanted):
        raise ModelFileError(f"{path}: repeated entries in {sorted(names)}")
    found = {}
    for name in entries:
        try:
            found[name] = _npy(zf.read(name + ".npy"))  # zf.read checks the CRC
        except _DAMAGE as exc:
            raise ModelFileError(
                f"{path}: not a readable {what} (entry {name!r}: {_reason(exc)})"
            ) from exc
    meta_entry = found.pop("meta")
    if meta_entry.dtype.kind != "U" or meta_entry.ndim != 0:
        raise ModelFileError(
            f"{path}: meta must be a 0-d string holding JSON, got {meta_entry.dtype} "
            f"{meta_entry.shape}"
        )
    for name, arr in found.items():
        if arr.dtype.kind != "f":
            raise ModelFileError(f"{path}: {name} must be a float array, got dtype {arr.dtype}")
    meta = _json_object(str(meta_entry), path, "metadata")
    if meta.get("format") != fmt:
        raise ModelFileError(f"{path}: format {meta.get('format')!r}, expected {fmt!r}")
    if type(meta.get("version")) is not int or meta["version"] != version:  # True == 1
        raise ModelFileError(
            f"{path}: format version {meta.get('version')!r}, this release reads version {version}"
        )
    missing = sorted(set(meta_keys) - set(meta))
    if missing:
        raise ModelFileError(f"{path}: metadata lacks {missing}")
    unknown = sorted(set(meta) - {"format", "version", *meta_keys, *optional})
    if unknown:
        raise ModelFileError(f"{path}: metadata has unknown keys {unknown}")
    return found, meta


def _json_object(text: str, path: StrPath, what: str) -> dict[str, Any]:
    """``text`` parsed as a JSON object (dict), else a ModelFileError naming ``path``."""
    if nesting(text) > MAX_NESTING:
        raise ModelFileError(f"{path}: {what} is nested too deeply to be JSON (more than "
                             f"{MAX_NESTING} levels)")
    try:
        obj = _DECODER.decode(text)
    except (ValueError, RecursionError) as exc:
        raise ModelFileError(f"{path}: {what} is not JSON ({_reason(exc)})") from exc
    if not isinstance(obj, dict):
        raise ModelFileError(f"{path}: {what} must be a JSON object, got {type(obj).__name__}")
    return obj


def read_json_object(path: StrPath, what: str) -> dict[str, Any]:
    """Read a UTF-8 JSON file that holds one object (``study.json``, configs).

    Parameters
    ----------
    path : path
    what : str
        What the file is, for messages ("study file").

    Returns
    -------
    dict
        The parsed object; integers beyond 64 bits are refused, other values unchecked (the
        caller's schema checks them).

    Raises
    ------
    ModelFileError
        A directory, an unreadable file, bytes that are not UTF-8 text, text that is not JSON
        (truncated, binary), JSON that is not an object; the message starts with ``path``.
    FileNotFoundError
        No file at ``path``.
    """
    raw = _read_file(path, what)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ModelFileError(f"{path}: {what} is not UTF-8 text ({_reason(exc)})") from exc
    return _json_object(text, path, what)


def read_document(path: StrPath, what: str, *, toml: bool = False,
                  max_bytes: int | None = None) -> Any:
    """The JSON (or, with ``toml``, TOML) document in a file the user gave.

    Parameters
    ----------
    path : path
    what : str
        What the file is, for messages ("input config", "population file").
    toml : bool
        Parse TOML instead of JSON.
    max_bytes : int, optional
        The largest file accepted (bytes); larger files are refused before they are parsed,
        so that a huge file costs no time. None: no cap.

    Raises
    ------
    ArgumentError
        ``"<path>: ..."``: the file cannot be read, is larger than ``max_bytes``, is not UTF-8
        text, is not valid JSON/TOML (truncated, binary, a number beyond Python's limits) or
        is nested too deeply.
    """
    path = Path(path)
    try:
        with path.open("rb") as f:
            raw = f.read() if max_bytes is None else f.read(max_bytes + 1)
    except OSError as exc:
        raise ArgumentError(f"{path}: cannot read the {what}: {exc.strerror or exc}") from exc
    if max_bytes is not None and len(raw) > max_bytes:
        raise ArgumentError(f"{path}: the {what} is larger than {max_bytes} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ArgumentError(
            f"{path}: the {what} is not UTF-8 text (byte {exc.object[exc.start]:#04x} at "
            f"offset {exc.start})"
        ) from exc
    kind = "TOML" if toml else "JSON"
    if nesting(text) > MAX_NESTING:
        raise ArgumentError(f"{path}: the {what} is nested too deeply to be {kind} (more "
                            f"than {MAX_NESTING} levels)")
    try:
        return tomllib.loads(text) if toml else json.loads(text)
    except ValueError as exc:  # JSONDecodeError, TOMLDecodeError, a too long integer
        message = " ".join(str(exc).split())
        raise ArgumentError(f"{path}: not a valid {what} ({kind}: {message})") from exc
    except RecursionError as exc:
        raise ArgumentError(f"{path}: the {what} is nested too deeply to be {kind}") from exc
