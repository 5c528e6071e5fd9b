"""The real-time iteration of the re-linearised MPC: its condensed predictions against the
stage-by-stage recursion, its QP iterated to convergence against a full nonlinear solve of
the same problem (an independent single-shooting solve: scipy's L-BFGS-B on the cost of
the model's own rollout, gradient by the adjoint), with a quadratic cost and with a cost on
observables, and the observable cost's checks."""

import numpy as np
import pytest
import scipy.optimize

from mpc_koopman import EDMD
from mpc_koopman.benchmarks import van_der_pol
from mpc_koopman.control.mpc.ltv import ObservableCost, RelinearizedMPC, plan_matrices
from mpc_koopman.core.errors import ArgumentError, DimensionError

N, Q, R = 12, np.diag([1.0, 0.5]), 0.05 * np.eye(1)
X0, X_REF = np.array([0.6, -0.4]), np.zeros(2)


@pytest.fixture(scope="module")
def model():
    return EDMD("poly:degree=3", dt=van_der_pol.DT).fit(van_der_pol.episodes(n=60, T=80, seed=0))


def _observables(X):
    return np.column_stack([1.0 - np.cos(3.0 * X[:, 0]), X[:, 1] ** 2])


def _observables_jacobian(X):
    J = np.zeros((len(X), 2, 2))
    J[:, 0, 0], J[:, 1, 1] = 3.0 * np.sin(3.0 * X[:, 0]), 2.0 * X[:, 1]
    return J


COSTS = {"quadratic": None,
         "observables": ObservableCost(_observables, _observables_jacobian,
                                       np.diag([2.0, 1.0]), np.diag([4.0, 2.0]))}


def _single_shooting(model, cost, u_ss, box):
    """The optimal inputs (N, 1) of the nonlinear problem, solved afresh from the steady
    input: cost and gradient of the model's rollout (KoopmanModel.predict and linearize),
    L-BFGS-B in the box."""

    def value_and_gradient(flat):
        U = flat.reshape(N, 1)
        X = model.rollout(X0, U)
        value, lam = 0.0, np.zeros(2)
        grads = np.zeros((N, 1))
        for k in range(N, 0, -1):  # the adjoint, from the last state back
            e = X[k] - X_REF
            weight, Wg = (Q, None) if cost is None else (Q, cost.terminal if k == N
                                                             else cost.weight)
            value += e @ weight @ e
            lam = lam + 2 * weight @ e
            if cost is not None:
                r = cost.features(X[k][None])[0] - cost.features(X_REF[None])[0]
                G = cost.jacobian(X[k][None])[0]
                value += r @ Wg @ r
                lam = lam + 2 * G.T @ Wg @ r
            lin = model.linearize(X[k - 1], U[k - 1])
            v = U[k - 1] - u_ss
            value += v @ R @ v
            grads[k - 1] = 2 * R @ v + lin.B.T @ lam
            lam = lin.A.T @ lam
        return value, grads.ravel()

    res = scipy.optimize.minimize(value_and_gradient, np.tile(u_ss, N), jac=True,
                                  method="L-BFGS-B", bounds=[box] * N,
                                  options={"ftol": 1e-16, "gtol": 1e-12, "maxiter": 10000})
    return res.x.reshape(N, 1)


@pytest.mark.parametrize("name", list(COSTS))
def test_the_iterated_rti_step_is_the_full_sqp_solution(model, name):
    cost = COSTS[name]
    sqp = RelinearizedMPC(model, Q, R, N, -0.25, 0.25, terminal=Q, cost=cost, iterations=60)
    u = sqp.control(X0, X_REF)
    assert sqp.status.ok and sqp.formulation.sqp_steps > 1
    reference = _single_shooting(model, sqp.cost, sqp._u_ss, (-0.25, 0.25))
    assert np.abs(reference).max() == pytest.approx(0.25)  # the box binds
    np.testing.assert_allclose(sqp.u_plan, reference, atol=1e-6)
    np.testing.assert_allclose(u, reference[0], atol=1e-6)
    # converged: the plan's states are the model's rollout under its inputs (no gaps)
    np.testing.assert_allclose(sqp.x_plan, model.rollout(X0, sqp.u_plan), atol=1e-9)
    # one iteration a call (the real-time iteration) is one step of it: not yet there
    rti = RelinearizedMPC(model, Q, R, N, -0.25, 0.25, terminal=Q, cost=cost)
    rti.control(X0, X_REF)
    assert rti.formulation.sqp_steps == 1 and np.abs(rti.u_plan - reference).max() > 1e-6


@pytest.mark.parametrize("n", [1, 2, 7, 16, 33])
def test_condensed_predictions_are_the_stage_recursion(rng, n):
    nx, nu = 3, 2
    A = np.eye(nx) + 0.3 * rng.standard_normal((n, nx, nx))
    B, d = rng.standard_normal((n, nx, nu)), rng.standard_normal((n, nx))
    e0, v = rng.standard_normal(nx), rng.standard_normal((n, nu))
    Sx, Su, w = plan_matrices(A, B, d)
    e, E = e0, []
    for k in range(n):
        e = A[k] @ e + B[k] @ v[k] + d[k]
        E.append(e)
    np.testing.assert_allclose(Sx @ e0 + Su @ v.ravel() + w, np.concatenate(E), atol=1e-12)


def test_the_shifted_plan_warm_starts_the_next_call(model):
    """The second call from the state the first plan predicted starts from that plan
    shifted: its answer is close to the first plan's second input."""
    ctrl = RelinearizedMPC(model, Q, R, N, -0.25, 0.25, terminal=Q, cost=COSTS["observables"])
    ctrl.control(X0, X_REF)
    first = ctrl.u_plan.copy()
    ctrl.control(ctrl.x_plan[1], X_REF)
    assert ctrl.status.ok and abs(ctrl.u_plan[0, 0] - first[1, 0]) < 0.05


def test_bad_costs_and_iterations_are_refused(model):
    good = COSTS["observables"]
    with pytest.raises(TypeError, match="ObservableCost"):
        RelinearizedMPC(model, Q, R, N, -1, 1, cost=lambda x: x)
    with pytest.raises(DimensionError, match="jacobian must give"):
        RelinearizedMPC(model, Q, R, N, -1, 1, cost=ObservableCost(
            good.features, lambda X: np.zeros((len(X), 2, 3)), np.eye(2)))
    with pytest.raises(ArgumentError, match="weight"):
        RelinearizedMPC(model, Q, R, N, -1, 1, cost=ObservableCost(
            good.features, good.jacobian, -np.eye(2)))
    with pytest.raises(ArgumentError, match="iterations"):
        RelinearizedMPC(model, Q, R, N, -1, 1, iterations=0)


@pytest.fixture(scope="module")
def swing_up():
    """The swing-up's ltv-mpc as make_controller builds it (the task's observable cost and
    soft box), on EDMD of three pilot demonstrations."""
    import warnings

    import scenarios
    from mpc_koopman.control.factory import make_controller
    from mpc_koopman.models.fit import fit_model
    from mpc_koopman.rollout.demonstrations import pilot_demonstrations

    task = scenarios.get("cartpole_swingup")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = fit_model(pilot_demonstrations(task, 3, 0, noise=0.2), "ltv",
                          basis=task.extra["ltv_basis"], ridge=1e-6, task=task)
    return task, make_controller(model, task, horizon=20, solver="daqp")


def test_the_swing_up_controller_passes_the_common_checks(swing_up):
    task, ctrl = swing_up
    assert ctrl.cost is not None and ctrl.x_max[0] == 2.0  # the task's own settings
    X = np.array([[0.0, 0.0, np.pi, 0.0], [0.3, -0.2, 2.5, 1.0], [-0.5, 0.4, 0.3, -2.0]])
    loop = [ctrl.control(x, task.x_goal) for x in X]
    assert all(np.isfinite(u).all() and abs(u[0]) <= 1.0 for u in loop)
    ctrl.reset()
    fresh = [ctrl.control(x, task.x_goal) for x in X]
    np.testing.assert_array_equal(fresh, loop)  # reset: a fresh controller, bit for bit
    ctrl.reset()
    batch = np.array([ctrl.control_batch(X[i:i + 1].repeat(2, 0), task.x_goal)[0]
                      for i in range(3)])
    np.testing.assert_array_equal(batch[:, :], np.array(loop))  # row 0 is one closed loop
    other = ctrl.spawn()
    ctrl.control(X[1], task.x_goal)  # the original's memory does not reach the copy
    np.testing.assert_array_equal(other.control(X[0], task.x_goal), loop[0])
    with pytest.raises(ArgumentError, match="finite"):
        ctrl.control(np.full(4, np.nan), task.x_goal)
