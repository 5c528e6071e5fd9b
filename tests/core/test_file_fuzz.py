"""Damaged files: every load of a model or trial file returns a valid object or raises
ModelFileError naming the file, never another exception, never a non-finite array.

Real files (LinearModel.save, TrialRecord.save) get a bit flipped at every byte (a rotating
bit in the entries' payload, each of the eight bits in the zip and .npy headers and the zip
directory) and are cut at every length in the last kilobyte, every eighth length before;
hand-made files hold each wrong type, shape and value the format refuses; hypothesis writes
random metadata. The counts per campaign are printed at the end of the module ("fuzz: ..." lines).
"""

import io
import json
import math
import os
import re
import struct
import zipfile
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpc_koopman.core.errors import ModelFileError
from mpc_koopman.models.linear import LinearModel
from mpc_koopman.rollout.demonstrations import pilot_demonstrations
from mpc_koopman.rollout.records import TrialRecord, trial_path
from scenarios.lunar_lander import make_task
from tests import tally

TASK = make_task()
OUTCOMES = ("success", "crash", "out_of_bounds", "timeout", "aborted")  # as documented
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")

#: campaign -> Counter of results: tried, intact, changed (accepted garbage), refused,
#: traceback, non-finite
COUNTS = {}


@pytest.fixture(scope="module", autouse=True)
def report_counts():
    """At the end of the module, hand the counts to the run's tally (tests/tally.py)."""
    yield
    for name, c in COUNTS.items():
        tally.add(
            f"files: {name}",
            refused=c["refused"],
            accepted=c["intact"],
            garbage=c["changed"],
            traceback=c["traceback"],
            non_finite=c["non-finite"],
        )


# ---- real files --------------------------------------------------------------------------
def real_trial():
    """A trial of the heuristic pilot, as a study writes it (U_opt NaN on half the steps)."""
    (X, U), = pilot_demonstrations(TASK, 1, seed=5, noise=0.2)
    U_opt = U.copy()
    U_opt[: len(U) // 2] = np.nan
    return TrialRecord(
        participant="P01",
        paradigm="individual",
        phase="paradigm",
        trial=2,
        seed=4011,
        X=X,
        U_user=U,
        U_opt=U_opt,
        U_applied=np.clip(U, -1, 1),
        outcome="success",
        dt=TASK.dt,
        extra={"position": 1, "group": "individual", "practice": 7, "gate": "half-plane"},
    )


def real_model():
    rng = np.random.default_rng(3)
    return LinearModel(
        A=np.eye(6) + 0.01 * rng.standard_normal((6, 6)),
        B=0.1 * rng.standard_normal((6, 2)),
        c=0.01 * rng.standard_normal(6),
        dt=TASK.dt,
        basis="linear",
        data_digest="ab" * 32,
        extra={"participants": ["P01"], "trials": 3},
    )


def same_trial(a, b):
    """Equal arrays and metadata, NaN equal to NaN (a NaN may sit in ``extra``: JSON's text
    of the metadata compares it so)."""
    return (
        all(
            np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True)
            for k in ("X", "U_user", "U_opt", "U_applied")
        )
        and json.dumps(a.meta(), sort_keys=True) == json.dumps(b.meta(), sort_keys=True)
    )


def same_model(a, b):
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in "ABc") and (
        a.dt,
        a.basis,
        a.data_digest,
        a.extra,
    ) == (b.dt, b.basis, b.data_digest, b.extra)


def finite_trial(rec):
    """The record's arrays are consistent float arrays, finite where the format says."""
    T, nu = rec.U_applied.shape
    return (
        rec.X.ndim == 2
        and len(rec.X) == T + 1
        and rec.U_user.shape == rec.U_opt.shape == (T, nu)
        and all(np.isfinite(getattr(rec, k)).all() for k in ("X", "U_user", "U_applied"))
        and not np.isinf(rec.U_opt).any()
        and math.isfinite(rec.dt)
        and rec.dt > 0
    )


def finite_model(m):
    nx, nu = m.B.shape
    return (
        m.A.shape == (nx, nx)
        and m.c.shape == (nx,)
        and all(np.isfinite(getattr(m, k)).all() for k in "ABc")
        and math.isfinite(m.dt)
        and m.dt > 0
    )


KINDS = {
    "trial": (TrialRecord.load, finite_trial, same_trial),
    "model": (LinearModel.load, finite_model, same_model),
}


class Campaign:
    """Loads files of one kind and counts what happened; keeps the first few tracebacks."""

    def __init__(self, name, kind, original):
        self.load, self.finite, self.same = KINDS[kind]
        self.original = original
        self.counts = COUNTS.setdefault(name, Counter())
        self.failures = []

    def attempt(self, path, label):
        self.counts["tried"] += 1
        try:
            obj = self.load(path)
        except ModelFileError as exc:
            msg = str(exc)
            if msg.startswith(str(path)) and "\n" not in msg:
                self.counts["refused"] += 1
            else:
                self.counts["traceback"] += 1
                self.failures.append((label, f"message not one line naming the file: {msg!r}"))
            return
        except Exception as exc:  # noqa: BLE001 - exactly what this test is about
            self.counts["traceback"] += 1
            self.failures.append((label, repr(exc)))
            return
        if not self.finite(obj):
            self.counts["non-finite"] += 1
            self.failures.append((label, "loaded an invalid object"))
        elif self.original is not None and not self.same(obj, self.original):
            self.counts["changed"] += 1
            self.failures.append((label, "loaded different data"))
        else:
            self.counts["intact"] += 1

    def check(self):
        assert not self.failures, f"{len(self.failures)} bad loads, first: {self.failures[:5]}"


def structure_bytes(raw):
    """Indices of the bytes of an .npz that are zip or .npy structure (local headers, .npy
    headers, central directory), not an entry's payload."""
    payload = np.zeros(len(raw), bool)
    for info in zipfile.ZipFile(io.BytesIO(raw)).infolist():
        at = info.header_offset
        n_name, n_extra = struct.unpack("<HH", raw[at + 26 : at + 30])
        start = at + 30 + n_name + n_extra
        head = 10 + struct.unpack("<H", raw[start + 8 : start + 10])[0]  # .npy version 1.0
        payload[start + head : start + info.compress_size] = True
    return set(np.flatnonzero(~payload).tolist())


@pytest.mark.parametrize("kind", ["trial", "model"])
def test_bit_flips_are_refused_or_harmless(tmp_path, kind):
    original = real_trial() if kind == "trial" else real_model()
    good = original.save(tmp_path / f"{kind}.npz")
    raw = good.read_bytes()
    camp = Campaign(f"bit flips, {kind} file ({len(raw)} bytes)", kind, original)
    structure = structure_bytes(raw)
    # patched in place, one byte and back: rewriting the whole file costs ms on some disks
    with open(good, "r+b", buffering=0) as fh:
        for i in range(len(raw)):
            for bit in range(8) if i in structure else (i % 8,):
                fh.seek(i)
                fh.write(bytes([raw[i] ^ (1 << bit)]))
                camp.attempt(good, f"byte {i} bit {bit}")
            fh.seek(i)
            fh.write(raw[i : i + 1])
    camp.check()
    assert camp.counts["refused"] > len(raw) // 2  # the zip CRC sees payload flips


@pytest.mark.parametrize("kind", ["trial", "model"])
def test_truncations_and_extensions_are_refused(tmp_path, kind):
    original = real_trial() if kind == "trial" else real_model()
    path = original.save(tmp_path / f"{kind}.npz")
    raw = path.read_bytes()
    camp = Campaign(f"truncations, {kind} file ({len(raw)} bytes)", kind, original)
    lengths = sorted({*range(0, len(raw), 8), *range(max(0, len(raw) - 1024), len(raw))})
    for n in reversed(lengths):  # cut shorter and shorter in place
        os.truncate(path, n)
        camp.attempt(path, f"first {n} bytes")
    camp.check()
    assert camp.counts["refused"] == len(lengths)  # every cut loses the end of the directory
    ext = Campaign(f"appended bytes, {kind} file", kind, original)
    for tail in (b"\0", b"PK", b"PK\x05\x06", b"x" * 21, b"\xff" * 300, raw[-22:]):
        path.write_bytes(raw + tail)
        ext.attempt(path, f"+{tail[:8]!r}")
    ext.check()


# ---- hand-made trial files ---------------------------------------------------------------
def write_archive(path, meta, **arrays):
    """An .npz as np.savez writes it, of ``arrays`` and ``meta`` (a JSON-serialisable value,
    or an array used as is)."""
    if not isinstance(meta, np.ndarray):
        meta = np.array(json.dumps(meta))
    np.savez(path, meta=meta, **arrays)
    return path


def trial_parts(T=5, nx=6, nu=2):
    rng = np.random.default_rng(0)
    rec = TrialRecord(
        "P01",
        "user",
        "paradigm",
        3,
        42,
        rng.standard_normal((T + 1, nx)),
        rng.standard_normal((T, nu)),
        np.full((T, nu), np.nan),
        rng.standard_normal((T, nu)),
        "crash",
        0.02,
        {"position": 1, "practice": 4, "group": "individual", "actuator_aware": False},
    )
    arrays = {k: getattr(rec, k) for k in ("X", "U_user", "U_opt", "U_applied")}
    return rec.meta(), arrays


BAD_TRIAL_META = [
    ({"participant": 7}, "participant must be a string, got int"),
    ({"participant": "../x"}, "participant '../x' is not a safe name"),
    ({"participant": ""}, "participant '' is not a safe name"),
    ({"participant": None}, "participant must be a string, got NoneType"),
    ({"paradigm": "robot"}, "paradigm must be one of .*, got 'robot'"),
    ({"paradigm": ["user"]}, r"paradigm must be one of .*, got \['user'\]"),
    ({"phase": "test"}, "phase must be one of .*, got 'test'"),
    ({"phase": 0}, "phase must be one of .*, got 0"),
    ({"trial": "zero"}, "trial must be an integer, got str"),
    ({"trial": True}, "trial must be an integer, got bool"),
    ({"trial": 1.5}, "trial must be an integer, got float"),
    ({"trial": 3.0}, "trial must be an integer, got float"),
    ({"trial": -1}, "`trial == -1`, must be >= 0"),
    ({"trial": 10**30}, "exceeds 64 bits"),
    ({"seed": "abc"}, "seed must be an integer, got str"),
    ({"seed": True}, "seed must be an integer, got bool"),
    ({"seed": -1}, "`seed == -1`, must be >= 0"),
    ({"seed": 2**32}, "`seed == 4294967296`, must be <= 4294967295"),
    ({"outcome": "exploded"}, "outcome must be one of .*, got 'exploded'"),
    ({"outcome": None}, "outcome must be one of .*, got None"),
    ({"dt": 0}, "`dt == 0`, must be > 0"),
    ({"dt": -0.02}, "`dt == -0.02`, must be > 0"),
    ({"dt": "0.02"}, "dt must be a real number, got str"),
    ({"dt": True}, "dt must be a real number, got bool"),
    ({"dt": float("nan")}, "`dt == nan`, must be finite"),
    ({"dt": float("inf")}, "`dt == inf`, must be finite"),
    ({"extra": [1, 2]}, "extra must be a dict .*, got list"),
    ({"extra": None}, "extra must be a dict .*, got NoneType"),
    ({"extra": "x"}, "extra must be a dict .*, got str"),
    ({"extra": {"position": "a"}}, r"extra\['position'\] must be an integer, got str"),
    ({"extra": {"position": -2}}, r"`extra\['position'\] == -2`, must be >= 0"),
    ({"extra": {"practice": 1.5}}, r"extra\['practice'\] must be an integer, got float"),
    ({"extra": {"group": 3}}, r"extra\['group'\] must be a string, got int"),
    ({"extra": {"actuator_aware": "yes"}}, r"extra\['actuator_aware'\] must be a boolean"),
    ({"extra": {"pace_hz": 0}}, r"`extra\['pace_hz'\] == 0`, must be > 0"),
    ({"extra": {"pace_hz": "50"}}, r"extra\['pace_hz'\] must be a real number, got str"),
    ({"version": True}, "format version True, this release reads version 1"),
    ({"version": 2}, "format version 2, this release reads version 1"),
    ({"version": "1"}, "format version '1', this release reads version 1"),
    ({"version": 1.0}, "format version 1.0, this release reads version 1"),
    ({"format": "mpc-koopman/linear-model"}, "format 'mpc-koopman/linear-model', expected"),
    ({"format": None}, "format None, expected 'mpc-koopman/trial'"),
    ({"colour": "red"}, r"metadata has unknown keys \['colour'\]"),
]
MISSING = ["format", "version", "participant", "paradigm", "phase", "trial", "seed", "outcome",
           "dt"]


@pytest.mark.parametrize("change, match", BAD_TRIAL_META, ids=lambda v: repr(v)[:40])
def test_trial_meta_of_a_wrong_type_is_refused_by_name(tmp_path, change, match):
    meta, arrays = trial_parts()
    path = write_archive(tmp_path / "t.npz", {**meta, **change}, **arrays)
    with pytest.raises(ModelFileError, match=f"^{re.escape(str(path))}: .*{match}"):
        TrialRecord.load(path)


@pytest.mark.parametrize("key", MISSING)
def test_trial_meta_missing_a_key_is_refused(tmp_path, key):
    meta, arrays = trial_parts()
    del meta[key]
    path = write_archive(tmp_path / "t.npz", meta, **arrays)
    if key == "format":
        match = "format None, expected 'mpc-koopman/trial'"
    elif key == "version":
        match = "format version None, this release reads version 1"
    else:
        match = rf"metadata lacks \['{key}'\]"
    with pytest.raises(ModelFileError, match=match):
        TrialRecord.load(path)


def test_trial_without_extra_loads_with_an_empty_one(tmp_path):
    meta, arrays = trial_parts()
    del meta["extra"]
    rec = TrialRecord.load(write_archive(tmp_path / "t.npz", meta, **arrays))
    assert rec.extra == {} and rec.steps == 5


@pytest.mark.parametrize(
    "name, value, match",
    [
        ("X", np.nan, r"X must be finite, found nan at index \(2, 3\)"),
        ("X", np.inf, r"X must be finite, found inf at index \(2, 3\)"),
        ("U_user", np.nan, r"U_user must be finite, found nan"),
        ("U_applied", -np.inf, r"U_applied must be finite, found -inf"),
        ("U_opt", np.inf, r"U_opt must be finite or NaN \(no u\*\), found inf at index \(2, 3\)"),
        ("X", np.zeros((5, 6)), "array shapes disagree"),
        ("X", np.zeros(36), "X must be 2-dimensional, got shape"),
        ("U_opt", np.zeros((5, 3)), "array shapes disagree"),
        ("U_user", np.zeros((5, 4, 1)), "U_user must be 2-dimensional"),
        ("X", np.full((6, 6), "1.0"), "X must be a float array, got dtype <U3"),
        ("X", np.zeros((6, 6), dtype=np.int64), "X must be a float array, got dtype int64"),
        ("U_user", np.zeros((5, 4), dtype=bool), "U_user must be a float array, got dtype bool"),
        ("U_applied", np.zeros((5, 4), complex), "U_applied must be a float array, got dtype"),
        ("X", np.array([1, "a"], dtype=object), "holds Python objects"),
    ],
    ids=lambda v: v if isinstance(v, str) else str(getattr(v, "dtype", v)),
)
def test_trial_arrays_wrong_values_dtypes_and_shapes_are_refused(tmp_path, name, value, match):
    """A float value is put at index (2, 3) of the array; an array replaces it."""
    meta, arrays = trial_parts(nx=6, nu=4)
    if isinstance(value, float):
        arrays[name] = arrays[name].copy()
        arrays[name][2, 3] = value
    else:
        arrays[name] = value
    path = write_archive(tmp_path / "t.npz", meta, **arrays)
    with pytest.raises(ModelFileError, match=f"^{re.escape(str(path))}: .*{match}"):
        TrialRecord.load(path)


def test_trial_u_opt_nan_means_no_u_star_and_loads(tmp_path):
    meta, arrays = trial_parts()
    arrays["U_opt"][1:3] = 0.5  # u* at two steps only
    rec = TrialRecord.load(write_archive(tmp_path / "t.npz", meta, **arrays))
    assert np.isnan(rec.U_opt[0]).all() and (rec.U_opt[1:3] == 0.5).all()


def _entries(path, entries):
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in entries:
            zf.writestr(name, data)
    return path


def _npy(header, payload=b""):
    """A .npy entry (version 1.0) with ``header`` as its header text."""
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header + payload


@pytest.mark.parametrize("loader", [TrialRecord.load, LinearModel.load], ids=["trial", "model"])
@pytest.mark.parametrize(
    "make, match",
    [
        (lambda p: p.write_bytes(b""), r"not a readable (trial|model) file \(BadZipFile"),
        (lambda p: p.write_text("A = [[1, 0], [0, 1]]\n"), "File is not a zip file"),
        (lambda p: p.write_text('{"format": "mpc-koopman/trial"}'), "File is not a zip file"),
        (lambda p: p.write_bytes(bytes(range(256)) * 8), "not a readable"),
        (lambda p: p.write_bytes(_npy(GOOD_HEADER, bytes(16))), "File is not a zip file"),
        (lambda p: _entries(p, []), "missing arrays"),
        (lambda p: _entries(p, [("meta.npy", b"")]), "missing arrays"),
        (lambda p: p.mkdir(), "is a directory, expected a (trial|model) file"),
    ],
    ids=["empty", "text", "json", "binary", "npy", "empty-zip", "only-meta", "directory"],
)
def test_whole_files_of_the_wrong_kind_are_refused(tmp_path, loader, make, match):
    path = tmp_path / "f.npz"
    make(path)
    with pytest.raises(ModelFileError, match=f"^{re.escape(str(path))}: .*{match}"):
        loader(path)


def test_missing_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        TrialRecord.load(tmp_path / "none.npz")
    (tmp_path / "dangling.npz").symlink_to(tmp_path / "gone.npz")
    with pytest.raises(FileNotFoundError):
        TrialRecord.load(tmp_path / "dangling.npz")


def _central(raw, name):
    """Offset of ``name``'s entry in the zip's central directory."""
    at = raw.index(b"PK\x01\x02")
    while raw[at + 46 : at + 46 + struct.unpack("<H", raw[at + 28 : at + 30])[0]] != name:
        at = raw.index(b"PK\x01\x02", at + 1)
    return at


@pytest.mark.parametrize(
    "offset, value, match",
    [
        (8, 0x01, "RuntimeError: File 'A.npy' is encrypted"),  # flag bit 0
        (10, 99, "NotImplementedError: That compression method is not supported"),
        (10, 8, "Bad CRC-32 for file 'A.npy'|zlib"),  # stored data read as deflated
        (6, 173, "NotImplementedError: zip file version 17.3"),  # version needed to extract
    ],
    ids=["encrypted", "method", "deflated", "version"],
)
def test_zip_directory_damage_is_refused(tmp_path, offset, value, match):
    path = real_model().save(tmp_path / "m.npz")
    raw = bytearray(path.read_bytes())
    at = _central(bytes(raw), b"A.npy")
    raw[at + offset] = raw[at + offset] | value if offset == 8 else value
    path.write_bytes(raw)
    with pytest.raises(ModelFileError, match=f"^{re.escape(str(path))}: not a readable model "
                       f"file .*{match}"):
        LinearModel.load(path)


GOOD_HEADER = b"{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }\n"


@pytest.mark.parametrize(
    "entry, match",
    [
        (_npy(b"{[]: 1}\n"), "TypeError: unhashable type"),
        (_npy(b"{'descr': '<f8', 'fortran_order': False, 'shape': (2,\n"), "TokenError"),
        (_npy(b"{'descr': '<f8', 'fortran_order': False, 'shape': (-2,), }\n"),
         r"negative shape \(-2,\)"),
        (_npy(b"{'descr': '<f8', 'fortran_order': False, 'shape': (3,), }\n", bytes(16)),
         r"header says shape \(3,\) of float64, the data hold 16 bytes"),
        (_npy(b"{'descr': '<f8', 'fortran_order': False, 'shape': (99999999999,), }\n"),
         "the data hold 0 bytes"),
        (_npy(b"{'descr': '|O', 'fortran_order': False, 'shape': (2,), }\n", bytes(16)),
         "holds Python objects"),
        (b"\x93NUMPY\x03\x00" + _npy(GOOD_HEADER, bytes(16))[8:], r"\.npy version \(3, 0\)"),
        (b"\x93NUMPZ\x01\x00" + _npy(GOOD_HEADER, bytes(16))[8:], "magic string is not correct"),
        (_npy(b"{'descr': '<f8'}\n"), "Header does not contain the correct keys"),
        (_npy(b"{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }\n")[:9],
         "EOFError|array header"),
        (_npy(b"{'descr': '<zz', 'fortran_order': False, 'shape': (2,), }\n", bytes(16)),
         "descr is not a valid dtype"),
    ],
    ids=["unhashable", "unbalanced", "negative", "short", "huge", "object", "v3", "magic",
         "keys", "cut", "dtype"],
)
def test_npy_header_damage_is_refused_by_entry(tmp_path, entry, match):
    meta = _npy(GOOD_HEADER, bytes(16))  # not reached: A is read first
    path = _entries(
        tmp_path / "bad.npz",
        [("A.npy", entry), ("B.npy", entry), ("c.npy", entry), ("meta.npy", meta)],
    )
    with pytest.raises(ModelFileError,
                       match=f"^{re.escape(str(path))}: not a readable model file \\(entry 'A': "
                       f".*{match}"):
        LinearModel.load(path)


def test_unexpected_and_repeated_entries_are_refused(tmp_path):
    meta, arrays = trial_parts()
    path = write_archive(tmp_path / "t.npz", meta, Y=np.zeros(3), **arrays)
    with pytest.raises(ModelFileError, match=r"unexpected entries \['Y.npy'\]"):
        TrialRecord.load(path)
    good = real_model().save(tmp_path / "m.npz")
    with zipfile.ZipFile(good) as zf:
        entries = [(n, zf.read(n)) for n in zf.namelist()]
    with pytest.warns(UserWarning, match="Duplicate name"):
        _entries(tmp_path / "dup.npz", entries + entries[:1])
    with pytest.raises(ModelFileError, match=r"repeated entries in \['A.npy', 'A.npy'"):
        LinearModel.load(tmp_path / "dup.npz")
    _entries(tmp_path / "odd.npz", entries + [("notes.txt", b"hi")])
    with pytest.raises(ModelFileError, match=r"unexpected entries \['notes.txt'\]"):
        LinearModel.load(tmp_path / "odd.npz")


@pytest.mark.parametrize(
    "meta, match",
    [
        (np.array(["{}", "{}"]), r"meta must be a 0-d string holding JSON, got <U2 \(2,\)"),
        (np.array(1.0), r"meta must be a 0-d string holding JSON, got float64 \(\)"),
        (np.array("{"), r"metadata is not JSON \(JSONDecodeError"),
        (np.array("[" * 100000), r"metadata is nested too deeply to be JSON \(more than 100"),
        (np.array('{"a": ' * 101 + "1" + "}" * 101), r"metadata is nested too deeply"),
        (np.array("[1, 2]"), "metadata must be a JSON object, got list"),
        (np.array('{"format": "mpc-koopman/trial", "version": 1, "trial": ' + "9" * 5000 + "}"),
         "metadata is not JSON"),
    ],
    ids=["2-d", "float", "truncated", "deep", "101-deep", "list", "5000-digit"],
)
def test_metadata_entry_damage_is_refused(tmp_path, meta, match):
    _, arrays = trial_parts()
    path = write_archive(tmp_path / "t.npz", meta, **arrays)
    with pytest.raises(ModelFileError, match=f"^{re.escape(str(path))}: {match}"):
        TrialRecord.load(path)


# ---- hand-made model files ---------------------------------------------------------------
def model_parts():
    m = real_model()
    meta = {"format": "mpc-koopman/linear-model", "version": 1, "nx": 6, "nu": 2, "dt": m.dt,
            "basis": m.basis, "data_digest": m.data_digest, "extra": m.extra}
    return meta, {"A": m.A, "B": m.B, "c": m.c}


@pytest.mark.parametrize(
    "change, match",
    [
        ({"version": True}, "format version True, this release reads version 1"),
        ({"version": 2}, "format version 2, this release reads version 1"),
        ({"version": "1"}, "format version '1', this release reads version 1"),
        ({"nx": True}, "nx and nu must be integers, got True and 2"),
        ({"nu": "2"}, "nx and nu must be integers, got 6 and '2'"),
        ({"nx": 5}, r"A has shape \(6, 6\), metadata says \(5, 5\)"),
        ({"dt": 0.0}, "`dt == 0.0`, must be > 0"),
        ({"dt": float("nan")}, "`dt == nan`, must be finite"),
        ({"dt": "0.02"}, "dt must be a real number, got str"),
        ({"dt": None}, "dt must be a real number, got NoneType"),
        ({"basis": 3}, "basis must be a string or None, got int"),
        ({"data_digest": []}, "data_digest must be a string or None, got list"),
        ({"extra": [1]}, "extra must be a dict, got list"),
        ({"extra": None}, "extra must be a dict, got NoneType"),
        ({"seed": 1}, r"metadata has unknown keys \['seed'\]"),
        ({"A": np.full((6, 6), "1")}, "A must be a float array, got dtype <U1"),
        ({"B": np.zeros((6, 2), np.int32)}, "B must be a float array, got dtype int32"),
        ({"c": np.array([None] * 6)}, "holds Python objects"),
        ({"A": np.full((6, 6), np.nan)}, r"A must be finite, found nan at index \(0, 0\)"),
        ({"B": np.full((6, 2), np.inf)}, "B must be finite, found inf"),
        ({"c": np.array([0, 0, 0, 0, 0, -np.inf])}, r"c must be finite, found -inf at .*\(5,\)"),
        ({"A": np.zeros((6, 5))}, r"A has shape \(6, 5\), metadata says \(6, 6\)"),
        ({"c": np.zeros((6, 1))}, r"c has shape \(6, 1\), metadata says \(6,\)"),
        ({"A": np.zeros((6, 6), np.float32)}, None),  # another float width is a float array
    ],
    ids=lambda v: repr(v)[:30],
)
def test_model_files_of_wrong_types_and_values_are_refused(tmp_path, change, match):
    meta, arrays = model_parts()
    for k, v in change.items():
        (arrays if k in "ABc" else meta)[k] = v
    path = write_archive(tmp_path / "m.npz", meta, **arrays)
    if match is None:
        assert LinearModel.load(path).A.dtype == np.float64
        return
    with pytest.raises(ModelFileError, match=f"^{re.escape(str(path))}: .*{match}"):
        LinearModel.load(path)


def test_model_without_optional_keys_loads(tmp_path):
    meta, arrays = model_parts()
    for k in ("basis", "data_digest", "extra"):
        del meta[k]
    m = LinearModel.load(write_archive(tmp_path / "m.npz", meta, **arrays))
    assert (m.basis, m.data_digest, m.extra) == (None, None, {})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"basis": 1}, "basis must be a string or None, got int"),
        ({"data_digest": b"ab"}, "data_digest must be a string or None, got bytes"),
        ({"extra": [("a", 1)]}, "extra must be a dict, got list"),
    ],
)
def test_model_constructor_checks_metadata_types(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LinearModel(np.eye(2), np.ones((2, 1)), **kwargs)


# ---- hypothesis: random metadata ---------------------------------------------------------
def _big_int(v):
    if isinstance(v, bool):
        return False
    if isinstance(v, int):
        return not -(2**63) <= v < 2**63
    if isinstance(v, list):
        return any(_big_int(x) for x in v)
    if isinstance(v, dict):
        return any(_big_int(x) for x in v.values())
    return False


def _int(v, low=0, high=None):
    return type(v) is int and v >= low and (high is None or v <= high)


def _real(v):
    return type(v) in (int, float) and math.isfinite(v)


def _exact_float(v):
    """A real number that is exactly a float (``2**53 + 1`` is not: it reads as its neighbour)."""
    return _real(v) and float(v) == v


def trial_meta_ok(meta):
    """The documented rules of a trial file's metadata, written out independently."""
    required = {"format", "version", "participant", "paradigm", "phase", "trial", "seed",
                "outcome", "dt"}
    if not required <= set(meta) <= required | {"extra"} or _big_int(meta):
        return False
    extra = meta.get("extra", {})
    return (
        meta["format"] == "mpc-koopman/trial"
        and type(meta["version"]) is int
        and meta["version"] == 1
        and isinstance(meta["participant"], str)
        and NAME.fullmatch(meta["participant"]) is not None
        and meta["paradigm"] in ("user", "individual", "general", "expert", "none")
        and meta["phase"] in ("training", "observation", "paradigm")
        and _int(meta["trial"])
        and _int(meta["seed"], 0, 2**32 - 1)
        and meta["outcome"] in OUTCOMES
        and _exact_float(meta["dt"])
        and meta["dt"] > 0
        and isinstance(extra, dict)
        and all(_int(extra[k]) for k in ("position", "practice") if k in extra)
        and isinstance(extra.get("group", ""), str)
        and isinstance(extra.get("actuator_aware", False), bool)
        and ("pace_hz" not in extra or (_real(extra["pace_hz"]) and extra["pace_hz"] > 0))
    )


def model_meta_ok(meta):
    required = {"format", "version", "nx", "nu", "dt"}
    if not required <= set(meta) <= required | {"basis", "data_digest", "extra"}:
        return False
    if _big_int(meta):
        return False
    return (
        meta["format"] == "mpc-koopman/linear-model"
        and type(meta["version"]) is int
        and meta["version"] == 1
        and type(meta["nx"]) is int
        and type(meta["nu"]) is int
        and (meta["nx"], meta["nu"]) == (6, 2)
        and _exact_float(meta["dt"])
        and meta["dt"] > 0
        and all(meta.get(k) is None or isinstance(meta[k], str) for k in ("basis", "data_digest"))
        and isinstance(meta.get("extra", {}), dict)
    )


# JSON values as the format holds them (integers within int64: larger ones are refused on
# reading and writing, as tests/core/test_io.py and tests/rollout/test_records.py check)
JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**63 - 1)
    | st.floats()
    | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner,
                                                                 max_size=3),
    max_leaves=6,
)
PLAUSIBLE = {
    "format": st.sampled_from(["mpc-koopman/trial", "mpc-koopman/linear-model", "trial"]),
    "version": st.sampled_from([1, True, 1.0, "1", 2, 0]),
    "participant": st.from_regex(NAME, fullmatch=True) | st.sampled_from(["../x", "a/b", ".",
                                                                         "P 1", "x" * 65]),
    "paradigm": st.sampled_from(["user", "individual", "general", "expert", "none", "User"]),
    "phase": st.sampled_from(["training", "observation", "paradigm", "Paradigm", ""]),
    "trial": st.integers(-3, 2**70) | st.sampled_from([True, 2.0, "3"]),
    "seed": st.integers(-3, 2**33) | st.sampled_from([False, 1.5, "7"]),
    "outcome": st.sampled_from([*OUTCOMES, "restart", "Success"]),
    "dt": st.floats() | st.integers(-2, 2**70) | st.sampled_from([True, "0.02"]),
    "nx": st.sampled_from([6, 5, True, 6.0, "6"]),
    "nu": st.sampled_from([2, 1, False, 2.0]),
    "basis": st.sampled_from([None, "linear", 3]),
    "data_digest": st.sampled_from([None, "ab", []]),
    "extra": st.dictionaries(
        st.sampled_from(["position", "practice", "group", "actuator_aware", "pace_hz", "gate"]),
        JSON | st.integers(-2, 5) | st.floats(-1, 100),
        max_size=4,
    )
    | JSON,
}


@st.composite
def mutated(draw, base):
    """``base`` after up to three edits: a key deleted, or set to a plausible or an arbitrary
    JSON value (``extra`` and an unknown ``colour`` may be added)."""
    meta = dict(base)
    keys = sorted(set(base) | {"extra", "colour"})
    for _ in range(draw(st.integers(0, 3))):
        key = draw(st.sampled_from(keys))
        how = draw(st.sampled_from(["delete", "plausible", "json"]))
        if how == "delete":
            meta.pop(key, None)
        else:
            meta[key] = draw(PLAUSIBLE.get(key, JSON) if how == "plausible" else JSON)
    return meta


def _dump(meta):
    return np.array(json.dumps(meta))


# max_examples and the health checks only: derandomisation and the example database come from
# the profile tests/conftest.py selects (the "ci" profile under CI: the same draws every run).
HYP = settings(max_examples=400, deadline=None,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@pytest.fixture(scope="module")
def hyp_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("hypothesis")


def _hyp_load(kind, path, meta, ok, campaign="random"):
    counts = COUNTS.setdefault(f"hypothesis, {campaign} {kind} metadata", Counter())
    counts["tried"] += 1
    load = TrialRecord.load if kind == "trial" else LinearModel.load
    try:
        obj = load(path)
    except ModelFileError as exc:
        counts["refused"] += 1
        assert str(exc).startswith(str(path)) and "\n" not in str(exc)
        assert not ok, f"valid metadata refused: {exc}"
        return None
    except Exception:
        counts["traceback"] += 1
        raise
    counts["intact"] += 1
    assert ok, f"metadata outside the format accepted: {meta!r}"
    return obj


@HYP
@given(data=st.data())
def test_random_trial_metadata_loads_iff_valid(hyp_dir, data):
    base, arrays = trial_parts()
    meta = data.draw(mutated(base))
    path = write_archive(hyp_dir / "t.npz", _dump(meta), **arrays)
    rec = _hyp_load("trial", path, meta, trial_meta_ok(meta))
    if rec is not None:
        assert finite_trial(rec)
        for k in ("participant", "paradigm", "phase", "trial", "seed", "outcome"):
            assert getattr(rec, k) == meta[k] and type(getattr(rec, k)) is type(meta[k])
        assert rec.dt == meta["dt"] and type(rec.dt) is float
        assert json.dumps(rec.extra, sort_keys=True) == json.dumps(meta.get("extra", {}),
                                                                   sort_keys=True)


@HYP
@given(data=st.data())
def test_random_model_metadata_loads_iff_valid(hyp_dir, data):
    base, arrays = model_parts()
    meta = data.draw(mutated(base))
    path = write_archive(hyp_dir / "m.npz", _dump(meta), **arrays)
    m = _hyp_load("model", path, meta, model_meta_ok(meta))
    if m is not None:
        assert finite_model(m) and m.dt == meta["dt"]
        assert (m.basis, m.data_digest) == (meta.get("basis"), meta.get("data_digest"))


# Draws that once failed, tried on every run: ``dt`` an integer that a float rounds (hypothesis
# drew 2**53 + 1, which read back as 9007199254740992.0), and its variants; one line naming dt.
@pytest.mark.parametrize("kind", ["trial", "model"])
@pytest.mark.parametrize("dt", [2**53 + 1, 2**60 + 3, 2**63 - 1])
def test_a_dt_a_float_would_round_is_refused_by_name(tmp_path, kind, dt):
    base, arrays = trial_parts() if kind == "trial" else model_parts()
    path = write_archive(tmp_path / f"{kind}.npz", _dump({**base, "dt": dt}), **arrays)
    assert not (trial_meta_ok if kind == "trial" else model_meta_ok)({**base, "dt": dt})
    load = TrialRecord.load if kind == "trial" else LinearModel.load
    with pytest.raises(ModelFileError, match=r"`dt == \d+`, must be exactly a float") as err:
        load(path)
    assert str(err.value).startswith(str(path)) and "\n" not in str(err.value)


@pytest.mark.parametrize("kind", ["trial", "model"])
@pytest.mark.parametrize("dt", [2**53, 2**62, 3])
def test_an_integer_dt_that_is_exactly_a_float_loads_as_that_float(tmp_path, kind, dt):
    base, arrays = trial_parts() if kind == "trial" else model_parts()
    path = write_archive(tmp_path / f"{kind}.npz", _dump({**base, "dt": dt}), **arrays)
    obj = (TrialRecord.load if kind == "trial" else LinearModel.load)(path)
    assert obj.dt == dt and type(obj.dt) is float


@settings(max_examples=150, deadline=None)
@given(
    participant=st.from_regex(NAME, fullmatch=True),
    paradigm=st.sampled_from(["user", "individual", "general", "expert", "none"]),
    phase=st.sampled_from(["training", "observation", "paradigm"]),
    trial=st.integers(0, 2**63 - 1),
    seed=st.integers(0, 2**32 - 1),
    outcome=st.sampled_from(OUTCOMES),
    dt=st.floats(min_value=1e-300, max_value=1e300) | st.integers(1, 2**53),
    extra=st.fixed_dictionaries(
        {},
        optional={
            "position": st.integers(0, 99),
            "practice": st.integers(0, 2**63 - 1),
            "group": st.text(max_size=10),
            "actuator_aware": st.booleans(),
            "pace_hz": st.floats(min_value=1e-3, max_value=1e3),
            "note": JSON,
        },
    ),
)
def test_valid_trial_metadata_always_round_trips(
    hyp_dir, participant, paradigm, phase, trial, seed, outcome, dt, extra
):
    _, arrays = trial_parts()
    rec = TrialRecord(participant, paradigm, phase, trial, seed, outcome=outcome, dt=dt,
                      extra=extra, **arrays)
    path = rec.save(hyp_dir / "valid.npz")
    back = _hyp_load("trial", path, rec.meta(), True, "valid")
    assert same_trial(back, rec)


# ---- the analysis skips what it cannot read, by name -------------------------------------
def test_load_trials_lists_bad_files_by_name_and_keeps_the_good(tmp_path):
    rec = real_trial()
    good = rec.save(trial_path(tmp_path, "P01", "paradigm", "individual", 0))
    meta, arrays = trial_parts()
    arrays["X"][1, 1] = np.nan
    nan_file = write_archive(tmp_path / "trials" / "P01" / "paradigm-user-000.npz", meta, **arrays)
    cut = tmp_path / "trials" / "P01" / "paradigm-user-001.npz"
    cut.write_bytes(good.read_bytes()[:500])
    (tmp_path / "trials" / "P02.npz").mkdir()
    from mpc_koopman.study.analysis import load_trials

    records, bad = load_trials(tmp_path)
    assert [r.trial for r in records] == [rec.trial] and len(bad) == 3
    assert any(b.startswith(f"{nan_file}: X must be finite") for b in bad)
    assert any(b.startswith(f"{cut}: not a readable trial file") for b in bad)
    assert any(b.startswith(f"{tmp_path / 'trials' / 'P02.npz'}: is a directory") for b in bad)
