import pickle
import warnings

import numpy as np
import pytest

from mpc_koopman import EDMD, RankDeficiencyWarning, basis
from mpc_koopman.core.errors import DimensionError
from tests.conftest import random_affine_system, simulate_episodes


@pytest.fixture
def affine(rng):
    A, B, c = random_affine_system(rng)
    eps = simulate_episodes(lambda x, u: A @ x + B @ u + c, rng, 6, 2, n_episodes=6, T=80)
    return A, B, c, eps


def test_linear_recovers_affine_system_exactly(affine):
    A, B, c, eps = affine
    model = EDMD(basis.Linear(), dt=0.02).fit(eps)
    lin = model.linearize()
    np.testing.assert_allclose(lin.A, A, atol=1e-8)
    np.testing.assert_allclose(lin.B, B, atol=1e-8)
    np.testing.assert_allclose(lin.c, c, atol=1e-8)
    assert lin.dt == 0.02 and lin.basis == "linear" and lin.data_digest == model.data_digest
    X, U = eps[2]
    np.testing.assert_allclose(model.predict(X[5], U[5]), X[6], atol=1e-8)
    np.testing.assert_allclose(model.rollout(X[0], U), X, atol=1e-6)


def test_never_pairs_across_episode_boundaries(affine):
    A, B, c, eps = affine
    # Concatenating the episodes into one would create pairs (last x of one, first x of the
    # next) that break the affine law; fitting them separately must stay exact.
    X = np.vstack([eps[0][0], eps[1][0]])
    U = np.vstack([eps[0][1], np.zeros((1, 2)), eps[1][1]])
    joined = EDMD(basis.Linear()).fit([(X, U)]).linearize()
    separate = EDMD(basis.Linear()).fit(eps[:2]).linearize()
    assert abs(joined.A - A).max() > 1e-4
    np.testing.assert_allclose(separate.A, A, atol=1e-8)


def test_polynomial_recovers_polynomial_system(rng):
    # x+ = 0.9 x + 0.1 x0^2 x1 - 0.2 u^2 + 0.05 (in the span of Polynomial(3) on z = [x, u])
    def step(x, u):
        return np.array(
            [
                0.9 * x[0] + 0.1 * x[0] ** 2 * x[1] - 0.2 * u[0] ** 2 + 0.05,
                0.8 * x[1] + 0.3 * x[0] * u[0],
            ]
        )

    # short episodes from bounded random starts (a long orbit of a polynomial map blows up)
    eps = []
    for _ in range(40):
        X = [rng.uniform(-0.5, 0.5, 2)]
        U = rng.uniform(-0.5, 0.5, (3, 1))
        for u in U:
            X.append(step(X[-1], u))
        eps.append((np.array(X), U))
    model = EDMD(basis.Polynomial(3)).fit(eps)
    for X, U in eps:
        np.testing.assert_allclose(model.predict(X[:-1], U), X[1:], atol=1e-8)
    z = np.array([0.3, -0.2, 0.4])
    lin = model.linearize(z[:2], z[2:])
    J = np.array([[0.9 + 0.2 * z[0] * z[1], 0.1 * z[0] ** 2], [0.3 * z[2], 0.8]])
    np.testing.assert_allclose(lin.A, J, atol=1e-7)
    np.testing.assert_allclose(lin.B[:, 0], [-0.4 * z[2], 0.3 * z[0]], atol=1e-7)
    np.testing.assert_allclose(lin.step(z[:2], z[2:]), step(z[:2], z[2:]), atol=1e-8)


@pytest.mark.parametrize("spec", ["linear", "poly:degree=2", "rbf:n_centers=8,kind=gauss"])
def test_chunked_accumulation_equals_one_lstsq(spec, rng, monkeypatch):
    from mpc_koopman.models import edmd

    monkeypatch.setattr(edmd, "CHUNK_ROWS", 7)  # force many chunks and chunk boundaries
    eps = [(rng.standard_normal((41, 3)), rng.standard_normal((40, 1))) for _ in range(3)]
    model = EDMD(spec).fit(eps)
    b = model.basis
    Psi = np.vstack([b.transform(np.hstack([X[:-1], U])) for X, U in eps])
    Xn = np.vstack([X[1:] for X, _ in eps])
    np.testing.assert_allclose(model.K_state, np.linalg.lstsq(Psi, Xn, rcond=None)[0], atol=1e-9)
    Psi_t = np.vstack([b.transform(np.hstack([X[:-2], U[:-1]])) for X, U in eps])
    Psi_n = np.vstack([b.transform(np.hstack([X[1:-1], U[1:]])) for X, U in eps])
    K = np.linalg.lstsq(Psi_t, Psi_n, rcond=None)[0]
    rest = [j for j in range(b.n_features) if not 1 <= j <= 3]
    np.testing.assert_allclose(model.K[:, rest], K[:, rest], atol=1e-9)


@pytest.mark.parametrize("spec", ["linear", "poly:degree=2"])
@pytest.mark.parametrize("ridge", [0.0, 0.5])
def test_recursive_update_equals_batch(spec, ridge, rng):
    eps = [(rng.standard_normal((61, 3)), rng.standard_normal((60, 2))) for _ in range(6)]
    batch = EDMD(spec, ridge=ridge).fit(eps)
    online = EDMD(spec, ridge=ridge)
    if ridge == 0:
        online.fit(eps[:2])
        rest = eps[2:]
    else:
        rest = eps
    for ep in rest:
        model = online.partial_fit([ep])
    np.testing.assert_allclose(model.K, batch.K, atol=1e-8)
    assert model.n_samples == batch.n_samples
    np.testing.assert_allclose(model.z_mean, batch.z_mean, atol=1e-12)


def test_forgetting_one_is_the_batch_fit_and_below_one_the_weighted_fit(rng):
    """RLS with forgetting lam: each transition weighs lam^(transitions added after it), so
    the state part equals the weighted least squares on all the data (1e-8); lam = 1 is the
    batch fit."""
    eps = [(rng.standard_normal((41, 2)), rng.standard_normal((40, 1))) for _ in range(4)]
    batch = EDMD("linear").fit(eps)
    plain = EDMD("linear", forgetting=1.0)
    plain.fit(eps[:1])
    for ep in eps[1:]:
        model = plain.partial_fit([ep])
    np.testing.assert_allclose(model.K, batch.K, atol=1e-8)
    lam = 0.97
    online = EDMD("linear", forgetting=lam)
    online.fit(eps[:1])
    for ep in eps[1:]:
        model = online.partial_fit([ep])
    Phi = np.vstack([np.hstack([np.ones((40, 1)), X[:-1], U]) for X, U in eps])
    Y = np.vstack([X[1:] for X, _ in eps])
    # the batch-fitted first episode's 40 transitions, then 120 added one by one
    w = np.concatenate([np.full(40, lam**120), lam ** np.arange(119, -1, -1.0)])
    W = np.linalg.solve(Phi.T @ (w[:, None] * Phi), Phi.T @ (w[:, None] * Y))
    np.testing.assert_allclose(model.K[:, 1:3], W, atol=1e-8)
    assert not np.allclose(model.K, batch.K, atol=1e-4)


@pytest.mark.parametrize("bad", [0.0, -0.5, 1.5, float("nan")])
def test_a_bad_forgetting_factor_is_refused(bad):
    with pytest.raises(ValueError, match="forgetting"):
        EDMD("linear", forgetting=bad)


def test_ridge_shrinks(rng):
    eps = [(rng.standard_normal((31, 2)), rng.standard_normal((30, 1)))]
    k0 = np.abs(EDMD("linear").fit(eps).K).sum()
    k1 = np.abs(EDMD("linear", ridge=100.0).fit(eps).K).sum()
    assert k1 < k0


def test_rank_deficient_data_warns_and_fits(rng):
    X = rng.standard_normal((51, 2))
    U = np.zeros((50, 1))  # the input never moves: its column is not identifiable
    with pytest.warns(RankDeficiencyWarning, match="rank deficient"):
        model = EDMD("linear").fit([(X, U)])
    assert np.all(np.isfinite(model.K))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        EDMD("linear", ridge=1e-3).fit([(X, U)])  # ridge makes it unique: no warning


def test_model_pickles(affine):
    model = EDMD("poly:degree=2").fit(affine[3])
    clone = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(clone.K, model.K)


@pytest.mark.parametrize(
    "episodes, match",
    [
        (
            [(np.full((5, 2), np.nan), np.zeros((4, 1)))],
            r"episodes\[0\]: X has a non-finite value nan at row 0",
        ),
        (
            [
                (np.zeros((5, 2)), np.zeros((4, 1))),
                (np.zeros((5, 2)), np.array([[0], [1], [np.inf], [0]])),
            ],
            r"episodes\[1\]: U has a non-finite value inf at row 2",
        ),
        ([(np.zeros((5, 2)), np.zeros((5, 1)))], r"episodes\[0\]: X must have one row more than U"),
        (
            [(np.zeros((5, 2)), np.zeros((4, 1))), (np.zeros((5, 3)), np.zeros((4, 1)))],
            r"episodes\[1\]: widths \(nx, nu\) = \(3, 1\) differ",
        ),
        ([(np.zeros(5), np.zeros((4, 1)))], r"episodes\[0\]: X must be \(T\+1, nx\)"),
        ([(np.zeros((3, 2)), np.zeros((2, 1)))], "fewer than the basis' 4 features"),
        ([], "episodes is empty"),
        ((np.zeros((5, 2)), np.zeros((4, 1))), "wrap a single one"),
    ],
)
def test_bad_data_is_refused(episodes, match):
    with pytest.raises(ValueError, match=match):
        EDMD("linear").fit(episodes)


def test_negative_ridge_is_refused(affine):
    with pytest.raises(ValueError, match="`ridge == -1`, must be >= 0"):
        EDMD("linear", ridge=-1).fit(affine[3])


def test_bad_basis_type():
    with pytest.raises(TypeError, match="basis must be a Basis"):
        EDMD(basis=3).fit([(np.zeros((5, 1)), np.zeros((4, 1)))])


def test_predict_shape_errors(affine):
    model = EDMD("linear").fit(affine[3])
    with pytest.raises(DimensionError, match=r"x must be \(n, 6\)"):
        model.predict(np.zeros(5), np.zeros(2))
    with pytest.raises(DimensionError, match=r"U must have shape \(T, 2\)"):
        model.rollout(np.zeros(6), np.zeros((3, 3)))
    with pytest.raises(DimensionError, match=r"x0 must be \(6,\)"):
        model.linearize(np.zeros(3))
