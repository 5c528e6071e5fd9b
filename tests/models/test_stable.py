"""The stability-aware lifted fit: the projection's spectral radius, the eigenvalues it
keeps, the refit of B and c, and ``stable="auto"`` (a plain fit unless it is unstable
beyond the limit, then projected with a warning)."""

import warnings

import numpy as np
import pytest

from mpc_koopman.benchmarks import van_der_pol
from mpc_koopman.core.errors import ArgumentError, DimensionError
from mpc_koopman.models.lifted import fit_lifted
from mpc_koopman.models.stable import (
    AUTO_LIMIT,
    DEFAULT_RADIUS,
    UnstableModelWarning,
    spectral_radius,
    stabilize,
)


@pytest.mark.parametrize("radius", [0.5, 1.0, DEFAULT_RADIUS])
@pytest.mark.parametrize("seed", range(4))
def test_the_projection_bounds_the_spectral_radius_and_keeps_the_rest(radius, seed):
    A = np.random.default_rng(seed).standard_normal((12, 12)) / 2.5
    assert spectral_radius(A) > radius
    S = stabilize(A, radius)
    assert spectral_radius(S) <= radius * (1 + 1e-9)
    inner = radius * (1 - 1e-5)  # (the projected ones lie within 1e-5 of the bound)
    before, after = np.linalg.eigvals(A), np.linalg.eigvals(S)
    inside = np.sort_complex(before[np.abs(before) < inner])
    kept = np.sort_complex(after[np.abs(after) < inner])
    assert len(kept) < len(after)
    np.testing.assert_allclose(kept, inside, atol=1e-9)
    assert np.isrealobj(S)


def test_a_stable_matrix_is_left_as_it_is():
    A = np.diag([0.5, -0.9]) + np.triu(np.ones((2, 2)), 1)
    np.testing.assert_array_equal(stabilize(A, 1.0), A)


def test_bad_arguments_are_refused():
    with pytest.raises(DimensionError, match="square"):
        stabilize(np.ones((2, 3)))
    with pytest.raises(ArgumentError, match="radius"):
        stabilize(np.eye(2), 0.0)
    with pytest.raises(ArgumentError, match="stable must be"):
        fit_lifted(van_der_pol.episodes(n=3, T=20), "rbf:n_centers=5", stable="yes")


def _poor_data():
    """Two short Van der Pol trajectories, a rich basis: the plain fit is unstable."""
    return van_der_pol.episodes(n=2, T=30, seed=0)


def test_the_stable_fit_is_within_its_bound_and_refits_b_and_c():
    data, spec = _poor_data(), "rbf:n_centers=30,kind=thinplate"
    plain = fit_lifted(data, spec, dt=van_der_pol.DT)
    assert spectral_radius(plain.A) > AUTO_LIMIT
    stable = fit_lifted(data, spec, dt=van_der_pol.DT, stable=1.0)
    assert spectral_radius(stable.A) <= 1.0 + 1e-9
    # B and c: the least squares of z+ - A z on [u, 1] with the projected A
    Z = [stable.lift(X) for X, _ in data]
    Y = np.vstack([z[1:] - z[:-1] @ stable.A.T for z in Z])
    Phi = np.vstack([np.hstack([U, np.ones((len(U), 1))]) for _, U in data])
    W = np.linalg.lstsq(Phi, Y, rcond=None)[0]
    np.testing.assert_allclose(np.hstack([stable.B, stable.c[:, None]]), W.T, atol=1e-6)
    X, U = van_der_pol.episodes(n=1, T=300, seed=9)[0]
    assert np.isfinite(stable.rollout(X[0], U)).all()


def test_auto_projects_only_an_unstable_fit_and_says_so():
    spec = "rbf:n_centers=30,kind=thinplate"
    with pytest.warns(UnstableModelWarning, match="too little or too poor data"):
        poor = fit_lifted(_poor_data(), spec, stable="auto")
    assert spectral_radius(poor.A) <= DEFAULT_RADIUS * (1 + 1e-9)
    rich = van_der_pol.episodes(n=100, T=100, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnstableModelWarning)
        auto = fit_lifted(rich, spec, stable="auto")
    np.testing.assert_array_equal(auto.A, fit_lifted(rich, spec).A)


def test_the_lifted_form_of_fit_model_is_never_unstable_and_its_mpc_flies():
    """What stopped the lifted study: the MPC on a plain fit of poor data cannot be built
    (its predictions overflow over the horizon); fit_model's lifted form projects the fit,
    and its MPC flies a closed loop."""
    from mpc_koopman.control.mpc.lifted import LiftedMPC
    from mpc_koopman.core.errors import NumericalError
    from mpc_koopman.models.fit import fit_model

    data, spec = _poor_data(), "rbf:n_centers=30,kind=thinplate"
    weights = np.eye(2), 0.1 * np.eye(1), 30, -1.0, 1.0
    with pytest.raises(NumericalError, match="unstable over the horizon"):
        LiftedMPC(fit_lifted(data, spec), *weights, solver="daqp")
    with pytest.warns(UnstableModelWarning):
        model = fit_model(data, "lifted", basis=spec, x_goal=np.zeros(2))
    assert spectral_radius(model.A) <= DEFAULT_RADIUS * (1 + 1e-9)
    ctrl = LiftedMPC(model, *weights, solver="daqp")
    x = np.array([0.5, 0.5])
    for _ in range(50):
        u = ctrl.control(x, np.zeros(2))
        assert np.isfinite(u).all() and abs(u[0]) <= 1.0
        x = van_der_pol.step(x, u)


def test_recursive_lifted_fit_equals_the_batch_fit_and_forgets():
    """LiftedRLS: fit then partial_fit is the batch fit of all the data (the same basis);
    with forgetting it follows a system that changed."""
    from mpc_koopman.models.lifted import LiftedRLS

    data = van_der_pol.episodes(n=20, T=60, seed=1)
    rls = LiftedRLS("poly:degree=3", ridge=1e-6, dt=van_der_pol.DT, stable=None)
    rls.fit(data[:8])
    model = rls.partial_fit(data[8:])
    batch = fit_lifted(data, "poly:degree=3", ridge=1e-6, dt=van_der_pol.DT)
    for a, b in ((model.A, batch.A), (model.B, batch.B), (model.c, batch.c)):
        np.testing.assert_allclose(a, b, atol=1e-7)
    assert rls.n_samples == 20 * 60
    # a system whose input gain doubled: forgetting moves the model's B towards it
    doubled = van_der_pol.episodes(n=20, T=60, seed=2, U=2 * np.random.default_rng(3).uniform(
        -1, 1, (20, 60, 1)))
    doubled = [(X, U / 2) for X, U in doubled]
    old_gain = float(model.B[1, 0])
    forgetting = LiftedRLS("poly:degree=3", ridge=1e-6, dt=van_der_pol.DT, forgetting=0.99)
    forgetting.fit(data)
    new = forgetting.partial_fit(doubled)
    assert float(new.B[1, 0]) > 1.8 * old_gain
    with pytest.raises(ArgumentError, match="forgetting"):
        LiftedRLS(forgetting=0.0)
    with pytest.raises(DimensionError, match="nx = 3"):
        forgetting.partial_fit([(np.zeros((3, 3)), np.zeros((2, 1)))])


def test_the_study_names_whose_lifted_model_was_projected():
    """fit_group_model (the study's fit): the projection's warning names the owner."""
    from mpc_koopman.rollout import TrialRecord
    from mpc_koopman.study.protocol import StudyConfig
    from mpc_koopman.study.runner import fit_group_model
    from tests.control.test_protocol import TASK

    records = [TrialRecord(participant="P02", paradigm="none", phase="observation", trial=k,
                           seed=k, X=np.hstack([X, X]), U_user=U, U_opt=U, U_applied=U,
                           outcome="timeout", dt=0.01)
               for k, (X, U) in enumerate(_poor_data())]
    config = StudyConfig(form="lifted", controller="mpc", basis="rbf:n_centers=30,kind=thinplate")
    with pytest.warns(UnstableModelWarning, match="the model of P02: the lifted model's "):
        model = fit_group_model(records, TASK, config, "P02")
    assert spectral_radius(model.A) <= DEFAULT_RADIUS * (1 + 1e-9)
