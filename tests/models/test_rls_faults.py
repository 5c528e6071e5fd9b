"""Faults of the recursion with forgetting (issue 23, class 6): every forgetting factor in
(0, 1] gives a finite model or a clean one-line refusal naming the cause, on random,
constant and near-DATA_LIMIT data, through a batch start and a ridge start; a refusal keeps
the model as it was.

Every case is counted (:mod:`tests.cases`); the table closes the run.
"""

import numpy as np
import pytest

from mpc_koopman import EDMD
from mpc_koopman.models.edmd import DATA_LIMIT
from mpc_koopman.study import StudyConfig, run_study
from scenarios.lunar_lander import make_task
from tests.cases import Cases

CASES = Cases("models: recursion with forgetting")
run_case = CASES.run
_report_cases = CASES.fixture()

FACTORS = [1e-300, 1e-3, 0.1, 0.5, 0.9, 0.97, 0.999, 1.0 - 1e-12, 1.0]
KINDS = ["random", "constant", "near-limit", "constant near-limit", "one transition", "zeros"]


def _episode(kind, rng, T=60, nx=3, nu=1):
    if kind == "one transition":
        return rng.normal(size=(2, nx)), rng.normal(size=(1, nu))
    if kind in ("constant", "constant near-limit", "zeros"):
        X, U = np.ones((T + 1, nx)), np.ones((T, nu))
        if kind == "zeros":
            X, U = X * 0.0, U * 0.0
    else:
        X, U = rng.uniform(-1, 1, (T + 1, nx)), rng.uniform(-1, 1, (T, nu))
    if "near-limit" in kind:
        X, U = X * 0.99 * DATA_LIMIT, U * 0.99 * DATA_LIMIT
    return X, U


def _rich(rng, T=80, nx=3, nu=1):
    return rng.uniform(-1, 1, (T + 1, nx)), rng.uniform(-1, 1, (T, nu))


def _finite_model(model):
    return np.isfinite(model.K).all() and np.isfinite(model.z_mean).all()


def test_the_example_forgetting_1e_3_fit_then_partial_fit_is_finite(rng):
    est = EDMD("linear", forgetting=1e-3)
    est.fit([_rich(rng)])
    run_case(lambda: est.partial_fit([_rich(rng)]), ok=_finite_model)


@pytest.mark.parametrize("basis", ["linear", "poly:degree=2"])
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("lam", FACTORS)
def test_every_factor_after_a_batch_fit_gives_a_finite_model_or_a_clean_refusal(
        rng, lam, kind, basis):
    est = EDMD(basis, forgetting=lam)
    est.fit([_rich(rng)])
    before = est._model
    for _ in range(3):  # repeated updates on the same kind: no wind-up over time
        kind_out, value = run_case(lambda: est.partial_fit([_episode(kind, rng)]),
                                   ok=_finite_model)
        if kind_out == "refused":  # nothing half-updated is kept
            assert est._model is before
            break
        before = value


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("lam", FACTORS)
def test_every_factor_from_a_ridge_start_gives_a_finite_model_or_a_clean_refusal(rng, lam, kind):
    est = EDMD("linear", ridge=1e-3, forgetting=lam)
    for _ in range(3):
        run_case(lambda: est.partial_fit([_episode(kind, rng)]), ok=_finite_model)


@pytest.mark.parametrize("lam, atol", [(1e-3, 1e-6), (0.5, 1e-6), (0.9, 2e-2)])
def test_directions_the_recent_data_leave_unexcited_keep_their_estimate(rng, lam, atol):
    """Constant data excite one direction: the floor keeps the rest of the operator near
    its last estimate instead of dividing by a vanishing Gram matrix. (At 0.9 the rich
    data's rows still weigh in after 60 new ones: the constant point maps near itself.)"""
    est = EDMD("linear", forgetting=lam)
    first = est.fit([_rich(rng, T=400)])
    X, U = np.ones((61, 3)), np.ones((60, 1))
    _, model = run_case(lambda: est.partial_fit([(X, U)]), ok=_finite_model)
    # the constant point maps to itself (what the new data say) ...
    np.testing.assert_allclose(model.predict(X[0], U[0]), X[0], atol=atol)
    # ... and the operator stays the size of the one fitted on rich data
    assert np.abs(model.K).max() < 10 * np.abs(first.K).max() + 1


@pytest.mark.parametrize("lam", [0.5, 1e-3])
def test_an_online_study_with_a_small_forgetting_factor_runs(tmp_path, lam):
    """The issue's example: ``study --online --forgetting 0.5`` flew into LinAlgError."""
    config = StudyConfig(online=True, forgetting=lam, controller="lqr", participants=1,
                         trials=3, observed=2, general=1, max_training=3, seed=4)
    ran = run_case(lambda: run_study(config, make_task(), tmp_path, progress=False))
    assert ran[0] == "accepted"
