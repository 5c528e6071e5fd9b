"""The lifted (Korda-Mezic) predictor and the MPC on it."""

import numpy as np
import pytest

from mpc_koopman.benchmarks import van_der_pol
from mpc_koopman.control.mpc.lifted import LiftedMPC
from mpc_koopman.models.lifted import fit_lifted
from tests.tolerances import NAMES, REFERENCE, REFERENCE_OPTIONS, tol


def _van_der_pol(n=60, T=100, seed=0):
    return van_der_pol.episodes(n=n, T=T, seed=seed)


def test_the_linear_lift_of_a_linear_system_is_exact():
    rng = np.random.default_rng(1)
    A = np.array([[0.9, 0.1], [0.0, 0.95]])
    B, c = np.array([[0.0], [0.1]]), np.array([0.01, -0.02])
    episodes = []
    for _ in range(5):
        x, U = rng.normal(size=2), rng.normal(size=(40, 1))
        X = [x]
        for u in U:
            x = A @ x + B @ u + c
            X.append(x)
        episodes.append((np.array(X), U))
    m = fit_lifted(episodes, "linear")
    assert m.nz == 2
    np.testing.assert_allclose(m.A, A, atol=1e-10)
    np.testing.assert_allclose(m.B, B, atol=1e-10)
    np.testing.assert_allclose(m.c, c, atol=1e-10)
    X, U = episodes[0]
    np.testing.assert_allclose(m.rollout(X[0], U), X, atol=1e-8)


def test_a_nonlinear_lift_predicts_van_der_pol_better_than_the_linear_one():
    train, test = _van_der_pol(seed=0), _van_der_pol(n=10, T=100, seed=1)

    def error(m):
        return np.mean([np.linalg.norm(m.rollout(X[0], U) - X) / np.linalg.norm(X)
                        for X, U in test])

    linear, rbf = fit_lifted(train, "linear"), fit_lifted(train, "rbf:n_centers=50")
    assert rbf.nz == 52 and (rbf.lift(np.zeros(2))[:2] == 0).all()
    assert error(rbf) < 0.7 * error(linear)


@pytest.fixture(scope="module")
def lifted_reference():
    model = fit_lifted(_van_der_pol(n=20), "rbf:n_centers=20")
    ref = LiftedMPC(model, np.eye(2), 0.1 * np.eye(1), 15, -0.1, 0.1, solver=REFERENCE,
                    form="cvxpy", shortcut=False, solver_options=REFERENCE_OPTIONS)
    ref.control(np.array([0.6, -0.4]), np.zeros(2))
    assert ref.status.ok and np.abs(ref.mpc.u_plan).max() >= 0.1 - 1e-6  # the box binds
    return model, ref.mpc.u_plan


@pytest.mark.parametrize("solver", [n for n in NAMES if not n.startswith("cvxpy")])
def test_the_lifted_mpc_agrees_with_a_cvxpy_formulation_of_the_same_problem(
        solver, lifted_reference):
    """Every back end on the condensed lifted QP against the cvxpy formulation of it."""
    model, plan = lifted_reference
    ours = LiftedMPC(model, np.eye(2), 0.1 * np.eye(1), 15, -0.1, 0.1, solver=solver,
                     form="condensed", shortcut=False)
    ours.control(np.array([0.6, -0.4]), np.zeros(2))
    assert ours.status.ok
    np.testing.assert_allclose(ours.mpc.u_plan, plan, atol=tol(solver, reference=True))


def test_the_lifted_mpc_refuses_a_model_of_another_kind_and_bad_states():
    from mpc_koopman.models.linear import LinearModel

    with pytest.raises(TypeError, match="LiftedModel"):
        LiftedMPC(LinearModel(np.eye(2), np.ones((2, 1))), np.eye(2), np.eye(1), 5, -1, 1)
    model = fit_lifted(_van_der_pol(n=5), "linear")
    ctrl = LiftedMPC(model, np.eye(2), np.eye(1), 5, -1, 1, solver="daqp")
    with pytest.raises(ValueError, match="x must have shape"):
        ctrl.control(np.zeros(3), np.zeros(2))


def test_a_study_flies_the_lifted_form_and_refuses_it_without_the_mpc(tmp_path):
    """--form lifted end to end (enough observed trials for a stable lift), and the options
    that cannot go together refused before any trial."""
    from mpc_koopman.cli import main
    from mpc_koopman.study import StudyConfig
    from mpc_koopman.study.analysis import load_trials

    out = tmp_path / "lifted"
    assert main(["study", "--participants", "2", "--trials", "1", "--observed", "10",
                 "--general", "1", "--max-training", "2", "--controller", "mpc",
                 "--form", "lifted", "--basis", "rbf:n_centers=10", "--no-progress",
                 "--out", str(out)]) == 0
    records, _ = load_trials(out)
    shared = [r for r in records if r.phase == "paradigm" and r.paradigm != "user"]
    assert shared and all(np.isfinite(r.U_opt).any() for r in shared)
    with pytest.raises(ValueError, match="lifted MPC"):
        StudyConfig(form="lifted")
    assert StudyConfig(form="joint").digest() == StudyConfig().digest()
    assert StudyConfig(form="lifted", controller="mpc").digest() != StudyConfig(
        controller="mpc").digest()
