"""The Van der Pol oracle (issue 25), small: the exact Jacobians of the step, the SQP's
convergence to a KKT point of the nonlinear problem, the oracle against the L-MPC on a short
reference, and the floors below every controller."""

import numpy as np
import pytest

from mpc_koopman.benchmarks import van_der_pol as vdp
from mpc_koopman.core.errors import ArgumentError

SHORT = (0.5, -0.5)  # a short reference: two transitions


def test_the_analytic_jacobians_are_the_complex_step_and_the_central_differences():
    rng = np.random.default_rng(0)
    X, U = rng.uniform(-1.5, 1.5, (40, 2)), rng.uniform(-1, 1, (40, 1))
    X = np.vstack([X, vdp.simulate(X[:1], rng.uniform(-1, 1, (1, 20, 1)))[0]])  # a trajectory
    U = np.vstack([U, rng.uniform(-1, 1, (21, 1))])
    A, B = vdp.step_jacobian(X, U)
    Ac, Bc = vdp.step_jacobian_complex(X, U)
    np.testing.assert_allclose(A, Ac, rtol=0, atol=1e-14)
    np.testing.assert_allclose(B, Bc, rtol=0, atol=1e-14)
    for i in range(0, len(X), 10):
        Af, Bf, _ = vdp.linearise(vdp.step, X[i], U[i])
        np.testing.assert_allclose(A[i], Af, rtol=0, atol=1e-8)
        np.testing.assert_allclose(B[i], Bf, rtol=0, atol=1e-8)


def test_the_sqp_converges_to_a_kkt_point_of_the_nonlinear_problem():
    x0, refs = np.array([0.0, 0.0]), np.full(40, 0.5)
    U, info = vdp.sqp_plan(x0, np.zeros(40), refs, tol=1e-6)
    assert info["converged"] == 1.0 and info["step"] <= 1e-6 and info["kkt"] <= 1e-6
    assert np.all(np.abs(U) <= 1.0) and np.any(U == 1.0)  # the bound is active
    # the KKT conditions from central differences of the true cost, not the SQP's gradient
    h = 1e-6
    E = h * np.eye(40)
    g = (vdp.plan_cost(x0, U + E, refs) - vdp.plan_cost(x0, U - E, refs)) / (2 * h)
    free = np.abs(U) < 1.0 - 1e-9
    scale = np.abs(g).max()
    assert np.all(np.abs(g[free]) <= 1e-4 * scale)
    assert np.all(g[U >= 1.0 - 1e-9] <= 1e-4 * scale)  # at +1: the cost falls going up
    assert np.all(g[U <= -1.0 + 1e-9] >= -1e-4 * scale)
    # and no feasible perturbation nearby does better
    rng = np.random.default_rng(1)
    trials = np.clip(U + 1e-3 * rng.normal(size=(200, 40)), -1.0, 1.0)
    assert vdp.plan_cost(x0, trials, refs).min() >= vdp.plan_cost(x0, U[None], refs)[0]


def test_the_sqp_from_other_starts_reaches_the_same_plan():
    x0, refs = np.array([0.5, 0.0]), np.full(30, -0.5)
    plans = [vdp.sqp_plan(x0, U0, refs)[0] for U0 in (np.zeros(30), np.full(30, -1.0))]
    np.testing.assert_allclose(plans[0], plans[1], atol=1e-5)


@pytest.fixture(scope="module")
def short_loops() -> dict:
    model = vdp.fit_predictor(n_centers=10, n=10, T=100)
    mpcs = vdp.tracking_errors(model, horizon=20, steps_each=80, reference=SHORT)
    oracle = vdp.oracle_tracking(horizon=20, steps_each=80, reference=SHORT)
    return {"mpcs": mpcs, "oracle": oracle, "model": model}


def test_the_oracle_is_no_worse_than_the_l_mpc_and_converges_at_every_step(short_loops):
    oracle, mpcs = short_loops["oracle"], short_loops["mpcs"]
    assert oracle["unconverged"] == 0.0 and oracle["kkt_max"] <= 1e-5
    # (not below the MPC at the origin at this short horizon: an MPC's optimum is its own
    # horizon's, not the closed loop's; docs/models.md)
    assert oracle["rms"] <= mpcs["local"]["rms"]


def test_the_floors_are_below_the_controllers_and_ordered():
    # one transition from rest at the origin, where every floor holds for every controller
    rise = vdp.rise_bound(steps_each=80, reference=(0.5,))
    segment = vdp.segment_optimum(steps_each=80, reference=(0.5,), R=1e-6)
    oracle = vdp.oracle_tracking(horizon=20, steps_each=80, reference=(0.5,))
    assert rise["rms"] <= segment["rms"] <= oracle["rms"]
    assert 0.0 < rise["rise_0"] < 0.8
    # no input sequence in the box gets nearer the new level than the reach allows
    rng = np.random.default_rng(2)
    U = rng.choice([-1.0, 1.0], (500, 80, 1)) * rng.uniform(0.5, 1.0, (500, 1, 1))
    U[:100] = 1.0  # full throttle towards 0.5
    e = vdp.simulate(np.zeros((500, 2)), U)[:, 1:, 0] - 0.5
    assert np.sqrt(np.mean(e**2, axis=1)).min() >= rise["rms"]


def test_the_preview_optimum_is_below_the_oracle_with_and_without_preview():
    blind = vdp.oracle_tracking(horizon=20, steps_each=30, reference=SHORT)
    seeing = vdp.oracle_tracking(horizon=20, steps_each=30, reference=SHORT, preview=True)
    best = vdp.preview_optimum(steps_each=30, reference=SHORT, R=1e-6)
    assert best["rms"] <= seeing["rms"] < blind["rms"]


def test_the_preview_loops_are_the_mpcs_and_preview_helps_each(short_loops):
    model, mpcs = short_loops["model"], short_loops["mpcs"]
    kw = {"horizon": 20, "steps_each": 80, "reference": SHORT}
    # without preview the QP at the origin is the project's MPC (its steady input is 0.8 r)
    blind = vdp.preview_tracking("linear", model, preview=False, **kw)
    assert blind["rms"] == pytest.approx(mpcs["linear"]["rms"], rel=1e-9)
    for kind in ("lifted", "linear", "local"):
        seeing = vdp.preview_tracking(kind, model, **kw)
        assert seeing["rms"] < vdp.preview_tracking(kind, model, preview=False, **kw)["rms"]
    with pytest.raises(ArgumentError, match="kind"):
        vdp.preview_tracking("nonlinear", model, **kw)
