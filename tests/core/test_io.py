"""mpc_koopman.core.io: atomic writes with the usual file mode, and the checked JSON reader."""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from mpc_koopman.core.errors import ArgumentError, ModelFileError
from mpc_koopman.core.io import (
    atomic_path,
    json_text,
    read_archive,
    read_json_object,
    write_bytes_atomic,
    write_text_atomic,
)

MODES = r"""
import os, stat, sys
from pathlib import Path
import numpy as np
from mpc_koopman.core.io import atomic_path, write_bytes_atomic, write_text_atomic
from mpc_koopman.models.linear import LinearModel

out = Path(sys.argv[1])
for umask in (0o022, 0o027, 0o077, 0o002):
    os.umask(umask)
    d = out / oct(umask)
    d.mkdir()
    open(d / "plain", "w").close()
    write_text_atomic(d / "text", "x")
    write_bytes_atomic(d / "bytes", b"x", durable=False)
    with atomic_path(d / "path") as tmp:
        tmp.write_bytes(b"x")
    LinearModel(np.eye(2), np.ones((2, 1))).save(d / "model.npz")
    modes = [f"{p.name}={stat.S_IMODE(p.stat().st_mode):o}" for p in sorted(d.iterdir())]
    print(oct(umask), *modes)
"""


def test_atomic_writes_get_the_mode_open_gives(tmp_path):
    """Not mkstemp's 0600: 0666 less the umask, as open() gives, for every umask."""
    done = subprocess.run(
        [sys.executable, "-c", MODES, str(tmp_path)], capture_output=True, text=True, check=True
    )
    lines = done.stdout.split("\n")[:-1]
    assert len(lines) == 4
    for line in lines:
        umask, *modes = line.split()
        want = f"{0o666 & ~int(umask, 8):o}"
        assert modes == [
            f"{name}={want}" for name in ("bytes", "model.npz", "path", "plain", "text")
        ], line


def test_atomic_write_leaves_no_temporary_and_keeps_the_old_file_on_failure(tmp_path):
    path = tmp_path / "a" / "f.txt"
    write_text_atomic(path, "old")
    with pytest.raises(RuntimeError, match="stop"):
        with atomic_path(path) as tmp:
            tmp.write_text("half")
            raise RuntimeError("stop")
    with pytest.raises(TypeError):
        write_bytes_atomic(path, "not bytes")
    assert path.read_text() == "old" and os.listdir(path.parent) == ["f.txt"]


@pytest.mark.parametrize(
    "content, match",
    [
        (b"", r"study file is not JSON \(JSONDecodeError: Expecting value"),
        (b'{"version": 2, "config": {', r"study file is not JSON \(JSONDecodeError"),
        (b"version = 2\n", r"study file is not JSON"),
        (b"[1, 2]", "study file must be a JSON object, got list"),
        (b"null", "study file must be a JSON object, got NoneType"),
        (b"\x89PNG\r\n\x1a\n\0\0", r"study file is not UTF-8 text \(UnicodeDecodeError"),
        ('{"id": "P\u00e9"}'.encode("latin-1"), "study file is not UTF-8 text"),
        (b'{"a": "\0"}\0', "study file is not JSON"),
        (b'{"seed": ' + b"1" * 30 + b"}", r"study file .*\(ValueError: integer 1{30} exceeds"),
        (b"[" * 100000, r"study file is nested too deeply to be JSON \(more than 100 levels\)"),
    ],
    ids=["empty", "truncated", "toml", "list", "null", "binary", "latin-1", "nul", "big-int",
         "deep"],
)
def test_read_json_object_refuses_damage_naming_the_file(tmp_path, content, match):
    path = tmp_path / "study.json"
    path.write_bytes(content)
    with pytest.raises(ModelFileError, match=f"^{re.escape(str(path))}: {match}") as info:
        read_json_object(path, "study file")
    assert "\n" not in str(info.value)


def test_read_json_object_reads_an_object_and_refuses_paths_that_are_no_file(tmp_path):
    path = tmp_path / "study.json"
    path.write_text(json.dumps({"version": 2, "config": {"seed": 2**63 - 1, "x": [1.5, None]}}))
    assert read_json_object(path, "study file") == {
        "version": 2,
        "config": {"seed": 2**63 - 1, "x": [1.5, None]},
    }
    folder = tmp_path / "d" / "study.json"
    folder.mkdir(parents=True)
    with pytest.raises(ModelFileError, match=r"study\.json: is a directory, expected a study"):
        read_json_object(folder, "study file")
    with pytest.raises(ModelFileError, match=r"cannot read the study file \(NotADirectoryError"):
        read_json_object(path / "x.json", "study file")
    with pytest.raises(FileNotFoundError):
        read_json_object(tmp_path / "none.json", "study file")


def test_json_text_refuses_what_the_readers_would_refuse():
    assert json.loads(json_text({"a": [1, 2.5, None]}, "extra")) == {"a": [1, 2.5, None]}
    with pytest.raises(ArgumentError, match=r"extra must be JSON-serialisable \(TypeError"):
        json_text({"a": object()}, "extra")
    with pytest.raises(ArgumentError, match=r"extra must be JSON-serialisable .*exceeds 64 bits"):
        json_text({"a": 2**64}, "extra")
    with pytest.raises(ArgumentError, match="extra must be JSON-serialisable"):
        json_text({"a": np.float32(1)}, "extra")


def test_read_archive_returns_writable_arrays_in_their_dtype(tmp_path):
    path = tmp_path / "a.npz"
    np.savez(path, A=np.arange(6.0).reshape(2, 3), meta=np.array(json.dumps(
        {"format": "f", "version": 3, "k": 1})))
    arrays, meta = read_archive(path, "f", 3, ["A"], ["k"], "test file")
    arrays["A"][0, 0] = 9.0
    assert arrays["A"].flags.writeable and arrays["A"].dtype == np.float64
    assert meta == {"format": "f", "version": 3, "k": 1}
    np.savez(path, A=np.asfortranarray(np.arange(6.0).reshape(2, 3)), meta=np.array(json.dumps(
        {"format": "f", "version": 3, "k": 1})))
    np.testing.assert_array_equal(read_archive(path, "f", 3, ["A"], ["k"], "test file")[0]["A"],
                                  np.arange(6.0).reshape(2, 3))
