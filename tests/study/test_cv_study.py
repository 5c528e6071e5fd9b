"""Model selection per fit in a study (``StudyConfig.cv``, ``study --cv K``; issue 25):
each model takes the study's basis or the linear one, whichever predicts its own data
better in cross-validation (an ltv model: the basis shrunk toward the linear one by the
weight that predicts best); refused where there is nothing to choose; out of the digest at
0; a tiny ltv study end to end."""

import numpy as np
import pytest

from mpc_koopman.cli import main
from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.models.cv import Candidate
from mpc_koopman.models.fit import fit_model
from mpc_koopman.models.shrink import fit_toward_linear
from mpc_koopman.rollout import TrialRecord
from mpc_koopman.study import StudyConfig
from mpc_koopman.study.runner import chosen_basis, fit_group_model
from scenarios.lunar_lander import make_task

POLY = "poly:degree=3"


@pytest.fixture(scope="module")
def task():
    return make_task()


def _episodes(step, n=6, T=32, noise=0.3, seed=0):
    """``n`` episodes of x+ = step(x, u) (nx = nu = 1) under random inputs, with noise."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        X, U = [rng.uniform(-1, 1, 1)], rng.uniform(-1, 1, (T, 1))
        for u in U:
            X.append(step(X[-1], u) + noise * rng.standard_normal(1))
        out.append((np.array(X), U))
    return out


@pytest.mark.parametrize("kwargs, says", [
    (dict(cv=1), "at least 2 folds"),
    (dict(cv=5), "the linear basis leaves nothing to choose"),
    (dict(cv=5, basis=POLY, form="switched"), "the switched form takes its basis"),
    (dict(cv=5, basis=POLY, online=True), "learning while flying"),
    (dict(cv=21, basis=POLY), "cv"),
    (dict(cv=-1, basis=POLY), "cv"),
    (dict(cv=2.5, basis=POLY), "cv"),
])
def test_cv_is_refused_where_there_is_nothing_to_choose(kwargs, says):
    with pytest.raises(ArgumentError, match=says):
        StudyConfig(**kwargs)


def test_cv_stays_out_of_the_digest_at_0():
    assert StudyConfig(cv=0).digest() == StudyConfig().digest()
    assert StudyConfig(basis=POLY).digest() != StudyConfig(basis=POLY, cv=5).digest()


def test_each_fit_takes_the_basis_that_predicts_its_data_better(task):
    config = StudyConfig(basis=POLY, cv=4, form="joint", controller="mpc")
    linear = _episodes(lambda x, u: 0.5 * x + u)  # (few noisy samples: the cubic overfits)
    curved = _episodes(lambda x, u: 0.9 * x - 0.5 * x ** 3 + 0.3 * u, n=8, T=40, noise=0.01)
    assert chosen_basis(linear, task, config) == Candidate("linear")
    assert chosen_basis(curved, task, config) == Candidate(POLY)
    # fewer episodes than two folds: the study's basis, as without cv
    assert chosen_basis(linear[:1], task, config) == Candidate(POLY)


def test_an_ltv_fit_takes_as_much_of_the_nonlinearity_as_its_data_supports(task):
    config = StudyConfig(basis=POLY, cv=4, form="ltv", controller="mpc")
    linear = _episodes(lambda x, u: 0.5 * x + u)
    curved = _episodes(lambda x, u: 0.9 * x - 0.5 * x ** 3 + 0.3 * u, n=8, T=40, noise=0.01)
    on_linear, on_curved = chosen_basis(linear, task, config), chosen_basis(curved, task, config)
    assert on_linear.basis == "linear" or on_linear.shrink >= 100  # (the cubic overfits)
    assert on_curved.basis == POLY and on_curved.shrink <= 10  # (the curvature is real)
    assert chosen_basis(linear[:1], task, config) == Candidate(POLY)
    # the study fits what was chosen: the shrunk model, between the plain and linear fits
    weights = StudyConfig(basis=POLY, cv=4, form="ltv", controller="mpc", ridge=0.0)
    records = [TrialRecord("P01", "none", "observation", i, 0, X, U, U, U, "crash", task.dt)
               for i, (X, U) in enumerate(linear)]
    model = fit_group_model(records, task, weights)
    expect = (fit_toward_linear(linear, POLY, on_linear.shrink, dt=task.dt)
              if on_linear.shrink else fit_model(linear, "ltv", basis="linear", dt=task.dt))
    assert np.allclose(model.K_state, expect.K_state)


def test_a_tiny_ltv_study_with_cv_flies_and_files_its_chosen_models(tmp_path):
    out = tmp_path / "s"
    argv = ["study", "--participants", "2", "--trials", "1", "--observed", "3", "--general",
            "1", "--max-training", "2", "--controller", "mpc", "--horizon", "10", "--form",
            "ltv", "--basis", "poly:degree=2", "--ridge", "1e-6", "--cv", "3",
            "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    assert '"cv": 3' in (out / "study.json").read_text()
    assert main(argv) == 0  # (resumed: the same study)
    other = [a if a != "3" else "4" for a in argv]  # (--cv 4, and --observed 4)
    assert main(other) == 2  # another study in that folder: refused
