import pickle

import numpy as np
import pytest

from mpc_koopman import basis
from mpc_koopman.core.errors import DimensionError, NotFittedError, UnknownNameError

D = 4


def make(name):
    rng = np.random.default_rng(0)
    return {
        "linear": lambda: basis.Linear(dim=D),
        "poly2": lambda: basis.Polynomial(2, dim=D),
        "poly3": lambda: basis.Polynomial(3, dim=D),
        "rbf-thinplate": lambda: basis.RBF(rng.standard_normal((7, D)), kind="thinplate"),
        "rbf-gauss": lambda: basis.RBF(rng.standard_normal((7, D)), kind="gauss", width=0.8),
    }[name]()


NAMES = ["linear", "poly2", "poly3", "rbf-thinplate", "rbf-gauss"]


@pytest.mark.parametrize("name", NAMES)
def test_jacobian_matches_finite_differences(name, rng):
    b = make(name)
    for _ in range(5):
        z = rng.standard_normal(D)
        J = b.jacobian(z)
        assert J.shape == (b.n_features, D)
        h = 1e-6
        num = np.column_stack(
            [
                (b.transform((z + h * e)[None]) - b.transform((z - h * e)[None]))[0] / (2 * h)
                for e in np.eye(D)
            ]
        )
        np.testing.assert_allclose(J, num, atol=1e-6, rtol=1e-5)


@pytest.mark.parametrize("name", NAMES)
def test_starts_with_constant_and_coordinates(name, rng):
    b = make(name)
    Z = rng.standard_normal((10, D))
    Psi = b.transform(Z)
    assert Psi.shape == (10, b.n_features)
    np.testing.assert_array_equal(Psi[:, 0], 1.0)
    np.testing.assert_array_equal(Psi[:, 1 : 1 + D], Z)
    assert len(b.feature_names()) == b.n_features


@pytest.mark.parametrize("name", NAMES)
def test_pickle_round_trip(name, rng):
    b = make(name)
    Z = rng.standard_normal((5, D))
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(b)).transform(Z), b.transform(Z))


@pytest.mark.parametrize("name", NAMES)
def test_wrong_width_is_refused(name):
    with pytest.raises(DimensionError, match=rf"Z must have shape \(n, {D}\)"):
        make(name).transform(np.zeros((3, D + 1)))


def test_polynomial_counts_and_names():
    b = basis.Polynomial(3, dim=8)
    assert b.n_features == 165 == basis.n_monomials(8, 3)
    names = basis.Polynomial(2, dim=2).feature_names(["x", "u"])
    assert names == ["1", "x", "u", "x^2", "x*u", "u^2"]


def test_polynomial_transform_equals_exponents(rng):
    b = basis.Polynomial(3, dim=3)
    Z = rng.standard_normal((6, 3))
    expected = np.prod(Z[:, None, :] ** b.exponents[None], axis=2)
    np.testing.assert_allclose(b.transform(Z), expected, rtol=1e-12)


def test_thinplate_is_zero_at_centre():
    c = np.array([[0.5, -0.5]])
    b = basis.RBF(c, kind="thinplate")
    assert b.transform(c)[0, -1] == 0.0
    np.testing.assert_array_equal(b.jacobian(c[0])[-1], 0.0)


def test_rbf_draws_centres_from_data(rng):
    Z = rng.standard_normal((50, 3))
    b = basis.RBF(n_centers=5, seed=1).fit(Z)
    assert b.centers.shape == (5, 3)
    assert all(any(np.array_equal(c, z) for z in Z) for c in b.centers)
    with pytest.raises(ValueError, match="at least n_centers=60"):
        basis.RBF(n_centers=60).fit(Z)


def test_unfitted_basis_raises():
    with pytest.raises(NotFittedError, match="not fitted"):
        _ = basis.Polynomial(2).n_features
    with pytest.raises(NotFittedError, match="no centres"):
        basis.RBF(dim=2).transform(np.zeros((1, 2)))


@pytest.mark.parametrize(
    "spec, cls, attrs",
    [
        ("linear", basis.Linear, {}),
        ("poly:degree=3", basis.Polynomial, {"degree": 3}),
        ("polynomial:degree=2", basis.Polynomial, {"degree": 2}),
        ("rbf:kind=gauss,width=0.5,n_centers=4", basis.RBF, {"kind": "gauss", "width": 0.5}),
    ],
)
def test_registry_builds_from_spec(spec, cls, attrs):
    b = basis.get(spec)
    assert isinstance(b, cls)
    for k, v in attrs.items():
        assert getattr(b, k) == v
    assert isinstance(basis.get(b.spec), cls)


def test_registry_errors():
    with pytest.raises(UnknownNameError, match="did you mean 'poly'"):
        basis.get("polu:degree=2")
    with pytest.raises(ValueError, match="bad options for basis 'poly'"):
        basis.get("poly:order=2")
    with pytest.raises(ValueError, match="`degree == 0`, must be >= 1"):
        basis.get("poly:degree=0")
    with pytest.raises(ValueError, match="kind must be one of"):
        basis.RBF(kind="cubic")
