import json
import zipfile

import numpy as np
import pytest

from mpc_koopman import LinearModel, ModelFileError
from mpc_koopman.core.errors import DimensionError


@pytest.fixture
def model(rng):
    return LinearModel(
        A=rng.standard_normal((4, 4)),
        B=rng.standard_normal((4, 2)),
        c=rng.standard_normal(4),
        dt=0.02,
        basis="linear",
        data_digest="ab12",
        extra={"note": "test"},
    )


def test_save_load_round_trip(model, tmp_path):
    path = model.save(tmp_path / "m.npz")
    back = LinearModel.load(path)
    for k in "ABc":
        np.testing.assert_array_equal(getattr(back, k), getattr(model, k))
    assert (back.dt, back.basis, back.data_digest, back.extra) == (
        0.02,
        "linear",
        "ab12",
        {"note": "test"},
    )
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".part")]


def test_save_is_atomic_on_failure(model, tmp_path, monkeypatch):
    path = tmp_path / "m.npz"
    model.save(path)
    before = path.read_bytes()
    monkeypatch.setattr(np, "savez", lambda *a, **k: (_ for _ in ()).throw(OSError("disk full")))
    with pytest.raises(OSError, match="disk full"):
        model.save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]


def _rewrite(path, **changes):
    with np.load(path) as d:
        arrays = {k: d[k] for k in d.files}
    meta = json.loads(str(arrays["meta"]))
    for k, v in changes.items():
        if k in arrays and k != "meta":
            arrays[k] = v
        else:
            meta[k] = v
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"version": 2}, "format version 2, this release reads version 1"),
        ({"format": "other"}, "format 'other'"),
        ({"B": np.zeros((4, 3))}, r"B has shape \(4, 3\), metadata says \(4, 2\)"),
        ({"c": np.zeros(5)}, r"c has shape \(5,\), metadata says \(4,\)"),
    ],
)
def test_load_refuses_bad_files(model, tmp_path, change, match):
    path = model.save(tmp_path / "m.npz")
    _rewrite(path, **change)
    with pytest.raises(ModelFileError, match=match):
        LinearModel.load(path)


def test_load_refuses_truncated_file(model, tmp_path):
    path = model.save(tmp_path / "m.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFileError, match="not a readable model file"):
        LinearModel.load(path)


def test_load_refuses_missing_arrays(tmp_path):
    path = tmp_path / "m.npz"
    np.savez(path, A=np.eye(2))
    with pytest.raises(ModelFileError, match=r"missing arrays \['B', 'c', 'meta'\]"):
        LinearModel.load(path)
    with pytest.raises(FileNotFoundError):
        LinearModel.load(tmp_path / "none.npz")


def test_archive_is_plain_npz(model, tmp_path):
    path = model.save(tmp_path / "m.npz")
    assert set(zipfile.ZipFile(path).namelist()) == {"A.npy", "B.npy", "c.npy", "meta.npy"}


@pytest.mark.parametrize(
    "kwargs, err, match",
    [
        (
            {"A": np.zeros((3, 2)), "B": np.zeros((3, 1))},
            DimensionError,
            r"A must have shape \(3, 3\)",
        ),
        ({"A": np.eye(3), "B": np.zeros((2, 1))}, DimensionError, r"B must have shape \(3, nu\)"),
        (
            {"A": np.eye(3), "B": np.zeros((3, 1)), "c": np.zeros(2)},
            DimensionError,
            r"c must have shape \(3,\)",
        ),
        ({"A": np.eye(2) * np.nan, "B": np.zeros((2, 1))}, ValueError, "A must be finite"),
        (
            {"A": np.eye(2), "B": np.zeros((2, 1)), "dt": 0.0},
            ValueError,
            "`dt == 0.0`, must be > 0",
        ),
    ],
)
def test_constructor_checks(kwargs, err, match):
    with pytest.raises(err, match=match):
        LinearModel(**kwargs)


def test_steady_input_holds_reference(rng):
    A = np.eye(3) + 0.1 * rng.standard_normal((3, 3))
    B = rng.standard_normal((3, 3))
    x_ref = rng.standard_normal(3)
    u_ss = np.array([0.2, -0.1, 0.4])
    c = x_ref - A @ x_ref - B @ u_ss
    m = LinearModel(A, B, c)
    np.testing.assert_allclose(m.steady_input(x_ref), u_ss, atol=1e-10)
    np.testing.assert_allclose(m.step(x_ref, m.steady_input(x_ref)), x_ref, atol=1e-10)


@pytest.mark.parametrize(
    "meta, match",
    [
        ([1, 2], "metadata must be a JSON object, got list"),
        ({"format": "mpc-koopman/linear-model", "version": 1, "nx": 4, "nu": 2},
         r"metadata lacks \['dt'\]"),
    ],
)
def test_load_refuses_bad_metadata(model, tmp_path, meta, match):
    path = model.save(tmp_path / "m.npz")
    with np.load(path) as d:
        arrays = {k: d[k] for k in d.files}
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    with pytest.raises(ModelFileError, match=match):
        LinearModel.load(path)
