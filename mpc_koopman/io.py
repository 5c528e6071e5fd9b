"""Atomic file writes: a file is written whole or not at all."""

import io
import json
import os
import tempfile
import zipfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .errors import ModelFileError


@contextmanager
def atomic_path(path, durable=True):
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.

    The temporary file lives in the same folder, so ``os.replace`` is a rename on one file
    system: a killed process leaves the old file or the new one, never a part. On an exception
    the temporary file is removed and ``path`` is left untouched. ``durable`` also flushes the
    data to disk before the rename (survives a power cut; costs about a millisecond).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        if durable:
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path, text):
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes_atomic(path, data, durable=True):
    """Write ``data`` (bytes-like) to ``path`` atomically, as :func:`atomic_path` does but
    through the temporary file's own descriptor (one open fewer: a study writes hundreds)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        with open(fd, "wb") as fh:
            fh.write(data)
            if durable:
                fh.flush()
                os.fsync(fd)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_archive(path, fmt, version, arrays, meta_keys, what):
    """Read an ``.npz`` archive of arrays plus a JSON ``meta`` entry, and check it.

    Parameters
    ----------
    path : path
    fmt, version : str, int
        The ``format`` and ``version`` the metadata must declare.
    arrays : iterable of str
        Arrays the archive must hold (besides ``meta``).
    meta_keys : iterable of str
        Keys the metadata must hold.
    what : str
        What the file is, for messages ("model file", "trial file").

    Returns
    -------
    arrays : dict of str to ndarray
    meta : dict

    Raises
    ------
    ModelFileError
        Unreadable or truncated archive, metadata that is not a JSON object, another format
        or version, a missing array or key; the message names the file and the problem.
    FileNotFoundError
        No file at ``path``.
    """
    try:
        # one read, then parse in memory: much cheaper than the zip reader's small reads
        with np.load(io.BytesIO(Path(path).read_bytes()), allow_pickle=False) as data:
            found = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
        raise ModelFileError(f"{path}: not a readable {what} ({exc})") from exc
    missing = sorted({*arrays, "meta"} - set(found))
    if missing:
        raise ModelFileError(f"{path}: missing arrays {missing}")
    try:
        meta = json.loads(str(found.pop("meta")))
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{path}: metadata is not JSON ({exc})") from exc
    if not isinstance(meta, dict):
        raise ModelFileError(f"{path}: metadata must be a JSON object, got {type(meta).__name__}")
    if meta.get("format") != fmt:
        raise ModelFileError(f"{path}: format {meta.get('format')!r}, expected {fmt!r}")
    if meta.get("version") != version:
        raise ModelFileError(
            f"{path}: format version {meta.get('version')!r}, this release reads version {version}"
        )
    missing = sorted(set(meta_keys) - set(meta))
    if missing:
        raise ModelFileError(f"{path}: metadata lacks {missing}")
    return found, meta
