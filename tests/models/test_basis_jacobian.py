"""Every basis's batched analytic Jacobian (``jacobian_batch``) against central finite
differences along trajectories (the points the re-linearised MPC linearises at), and the
batched lift-and-Jacobian the MPC calls equal to the checked public methods."""

import numpy as np
import pytest

from mpc_koopman import basis
from mpc_koopman.benchmarks import van_der_pol
from mpc_koopman.core.errors import ArgumentError

#: Every registered basis, as a spec on d = 5 (z = [x, u] of a 4-state, 1-input system).
SPECS = ["linear", "poly:degree=2", "poly:degree=3", "rbf:n_centers=8,kind=thinplate",
         "rbf:n_centers=8,kind=gauss,width=1.5", "trig:angles=2,degree=3",
         "trig:angles=(1,3),degree=2"]


def test_every_registered_basis_is_covered():
    assert {s.partition(":")[0] for s in SPECS} >= set(basis.names()) - {"polynomial"}


def _trajectory(rng, T=40):
    """z along a pendulum-like trajectory: the angle (entry 2) runs through full turns."""
    t = np.arange(T) * 0.05
    return np.column_stack([np.sin(t), np.cos(1.3 * t), 7.0 * t - 3.0, 2.0 * np.cos(t),
                            rng.uniform(-1, 1, T)])


@pytest.mark.parametrize("spec", SPECS)
def test_batched_jacobian_matches_finite_differences_along_a_trajectory(spec, rng):
    Z = _trajectory(rng)
    b = basis.get(spec).fit(np.vstack([Z, rng.standard_normal((30, 5))]))
    J = b.jacobian_batch(Z)
    assert J.shape == (len(Z), b.n_features, 5)
    h = 1e-6
    num = np.stack([(b.transform(Z + h * e) - b.transform(Z - h * e)) / (2 * h)
                    for e in np.eye(5)], axis=-1)
    np.testing.assert_allclose(J, num, atol=2e-6, rtol=1e-6)
    for i in (0, 17, len(Z) - 1):  # row i is the one-point Jacobian
        np.testing.assert_array_equal(J[i], b.jacobian(Z[i]))
    Psi, J2 = b._lift_and_jacobian(Z)  # (the MPC's unchecked path)
    np.testing.assert_array_equal(Psi, b.transform(Z))
    np.testing.assert_array_equal(J2, J)


def test_batched_jacobian_on_van_der_pol_trajectories():
    """The RBF lift of Korda and Mezic's example, along its own trajectories."""
    (X, U), = van_der_pol.episodes(n=1, T=60, seed=3)
    Z = np.hstack([X[:-1], U])
    b = basis.get("rbf:n_centers=20,kind=thinplate").fit(Z)
    h = 1e-6
    num = np.stack([(b.transform(Z + h * e) - b.transform(Z - h * e)) / (2 * h)
                    for e in np.eye(3)], axis=-1)
    np.testing.assert_allclose(b.jacobian_batch(Z), num, atol=1e-6, rtol=1e-6)


def test_trig_features_are_periodic_in_the_angles_and_named(rng):
    b = basis.get("trig:angles=2,degree=2").fit(rng.standard_normal((10, 5)))
    Z = rng.standard_normal((6, 5))
    turned = Z + 2 * np.pi * np.eye(5)[2]
    np.testing.assert_allclose(b.transform(turned)[:, 6:], b.transform(Z)[:, 6:], atol=1e-12)
    names = b.feature_names(["x", "v", "th", "w", "u"])
    assert "sin(th)*cos(th)" in names and len(names) == b.n_features
    assert "cos(th)^2" not in names  # (1 - sin^2)
    assert b.n_features == 1 + 5 + basis.n_monomials(6, 2) - 1 - 4 - 1
    assert basis.get("trig:angles=(1,3),degree=3").fit(Z).n_features == len(
        basis.get("trig:angles=(1,3),degree=3").fit(Z).feature_names())
    # no two features are linearly dependent on data: the lifted data have full rank
    Psi = basis.get("trig:angles=2,degree=3").fit(Z).transform(rng.standard_normal((400, 5)))
    assert np.linalg.matrix_rank(Psi) == Psi.shape[1]
    assert basis.get(b.spec).n_features_for(5) == b.n_features


def test_trig_refuses_bad_angles():
    with pytest.raises(ArgumentError, match="distinct"):
        basis.Trig(angles=(1, 1))
    with pytest.raises(ArgumentError, match="indices of z's 3 coordinates"):
        basis.Trig(angles=4).check_dimension(3)
    with pytest.raises(ArgumentError, match="angles"):
        basis.Trig(angles=())
