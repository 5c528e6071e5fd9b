"""EDMD shrunk toward the linear model (``models.shrink.fit_toward_linear``; issue 25): the
weight 0 is the plain fit, a large weight the linear basis' fit, the nonlinear part shrinks
as the weight grows (on a polynomial and an RBF basis); bad weights are refused; the
per-window errors and the median score of cross-validation (``models.cv``)."""

import math

import numpy as np
import pytest

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.models.cv import Candidate, cross_validate, multi_step_error, window_errors
from mpc_koopman.models.fit import fit_model
from mpc_koopman.models.shrink import SHRINK_WEIGHTS, fit_toward_linear


def _system(seed=0, n=8, T=40, noise=0.02):
    """x+ = 0.9 x + 0.3 x y-like curvature (nx = 2, nu = 1), with process noise."""
    rng, out = np.random.default_rng(seed), []
    for _ in range(n):
        x, U = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, (T, 1))
        X = [x]
        for u in U:
            x = np.array([0.9 * x[0] + 0.1 * x[1], 0.8 * x[1] + 0.3 * x[0] ** 2 + 0.2 * u[0]])
            X.append(x + noise * rng.standard_normal(2))
            x = X[-1]
        out.append((np.array(X), U))
    return out


@pytest.mark.parametrize("basis", ["poly:degree=2", "poly:degree=3",
                                   "rbf:n_centers=10,kind=gauss,width=1"])
def test_the_weight_goes_from_the_plain_fit_to_the_linear_one(basis):
    data = _system()
    plain = fit_model(data, "ltv", basis=basis)
    linear = fit_model(data, "ltv", basis="linear")
    assert np.allclose(fit_toward_linear(data, basis, 0.0).K, plain.K)
    assert fit_toward_linear(data, basis, math.inf).basis.spec == "linear"
    d = 1 + 2 + 1  # (the features [1, x, u])
    sizes = [np.abs(fit_toward_linear(data, basis, w).K_state[d:]).sum()
             for w in (0.0, *SHRINK_WEIGHTS)]
    assert all(b < a for a, b in zip(sizes, sizes[1:]))  # (less nonlinearity, weight by weight)
    far = fit_toward_linear(data, basis, 1e8).K_state
    assert np.abs(far[d:]).max() < 1e-4
    assert np.allclose(far[:d], linear.K_state, atol=1e-4)


def test_bad_weights_ridges_and_candidates_are_refused():
    data = _system(n=3)
    for weight in (-1.0, float("nan")):
        with pytest.raises(ArgumentError, match="weight"):
            fit_toward_linear(data, "poly:degree=2", weight)
    with pytest.raises(ArgumentError, match="ridge"):
        fit_toward_linear(data, "poly:degree=2", 10.0, ridge=-1.0)
    with pytest.raises(ArgumentError, match="shrink needs the ltv form"):
        cross_validate(data, [Candidate("poly:degree=2", form="lifted", shrink=10.0)], k=3)
    with pytest.raises(ArgumentError, match="aggregate"):
        cross_validate(data, [Candidate("linear")], k=3, aggregate="mean")


def test_window_errors_split_the_pooled_error_and_the_median_outlives_one_divergence():
    data = _system(noise=0.05)
    model = fit_model(data, "ltv", basis="poly:degree=2")
    w = window_errors(model, data, horizon=20)  # (2 windows of 20 steps per episode)
    assert w.shape == (2 * len(data),) and np.isfinite(w).all()
    assert math.isclose(math.sqrt(np.mean(w**2)), multi_step_error(model, data, horizon=20),
                        rel_tol=1e-9)
    # one episode from far off the data: the model's quadratic diverges there only
    X0, U0 = data[0]
    far = (X0 + 50.0, U0)
    w_far = window_errors(model, [*data[1:], far], horizon=20)
    assert np.isinf(w_far).sum() >= 1 and np.isfinite(np.median(w_far))
    assert multi_step_error(model, [*data[1:], far], horizon=20) == math.inf
    result = cross_validate([*data, far], [Candidate("poly:degree=2"), Candidate("linear")],
                            k=3, horizon=20, aggregate="median")
    assert math.isfinite(result.rows[0].mean) and "median over the held-out" in result.table()
