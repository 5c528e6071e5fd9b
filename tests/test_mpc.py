"""MPC on every available back end: agreement with the cvxpy reference, LQR limit,
steady state, soft/hard state bounds, fallbacks, warm start, argument errors."""

import functools

import control
import numpy as np
import pytest

import solvers
from mpc_koopman import LinearModel, lqr
from mpc_koopman.benchmarks import solver_compare
from mpc_koopman.errors import ArgumentError, DimensionError
from mpc_koopman.mpc import MPC

from .conftest import random_affine_system

NAMES = solvers.available()
BACKENDS = [pytest.param(n, id=n) for n in NAMES]
REFERENCE = "cvxpy-clarabel"
# First-input agreement with the reference. OSQP (ADMM, eps 1e-5 then polished) is stated
# at 1e-3; the accurate solvers at 1e-4 (they typically agree to 1e-7).
TOL = {"osqp": 1e-3, "qpsolvers:osqp": 1e-3, "qpsolvers:scs": 1e-3, "cvxpy-osqp": 1e-4}
REPORTS_INFEASIBLE = {n for n in NAMES if not n.startswith("qpsolvers:")} - {"proxqp"}

nx, nu = 6, 2
Q = np.diag([10.0, 10, 5, 1, 1, 1])
R = 0.1 * np.eye(nu)
U_MIN, U_MAX = -np.ones(nu), np.ones(nu)


def tol(name):
    return TOL.get(name, 1e-4)


def lander_like(c=None):
    """The comparison's lander-like model, without gravity unless ``c`` says otherwise."""
    return solver_compare.lander_like(c=np.zeros(nx) if c is None else c)


def random_model(seed):
    A, B, c = random_affine_system(np.random.default_rng(seed), nx=nx, nu=nu)
    return LinearModel(A=A, B=B, c=c, dt=0.05)


MODELS = {
    "lander": lander_like,
    "random0": lambda: random_model(0),
    "random1": lambda: random_model(1),
}


@functools.cache
def reference(model_name, horizon, state_bounds, du):
    kw = dict(x_min=-0.5 * np.ones(nx), x_max=0.5 * np.ones(nx)) if state_bounds else {}
    return MPC(
        MODELS[model_name](),
        Q,
        R,
        horizon,
        U_MIN,
        U_MAX,
        solver=REFERENCE,
        du_max=0.3 if du else None,
        **kw,
    )


def states(scale, n=3, seed=7):
    return np.random.default_rng(seed).standard_normal((n, nx)) * scale


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("model_name", list(MODELS))
@pytest.mark.parametrize("horizon", [5, 25])
def test_agrees_with_the_reference_input_box(name, model_name, horizon):
    ref = reference(model_name, horizon, False, False)
    mpc = MPC(MODELS[model_name](), Q, R, horizon, U_MIN, U_MAX, solver=name)
    x_ref = np.zeros(nx)
    active = 0
    for scale in (0.05, 3.0):  # inside, then far outside, the unconstrained region
        for x in states(scale):
            u, u_ref = mpc.control(x, x_ref), ref.control(x, x_ref)
            assert mpc.status in ("solved", "solved_inaccurate")
            np.testing.assert_allclose(u, u_ref, atol=tol(name))
            active += bool(np.any(np.isclose(np.abs(ref.u_plan), 1.0, atol=1e-6)))
    assert active >= 3  # the large states did hit the bounds


@pytest.mark.parametrize("name", BACKENDS)
def test_agrees_with_the_reference_rate_limit_condensed(name):
    """A rate limit without state bounds: the condensed form with constraint rows."""
    ref = reference("lander", 15, False, True)
    mpc = MPC(lander_like(), Q, R, 15, U_MIN, U_MAX, solver=name, du_max=0.3)
    assert mpc.form == ("cvxpy" if name.startswith("cvxpy-") else "condensed")
    ref.reset()
    x_ref = np.zeros(nx)
    for x in states(2.0):  # large states: the first input wants to jump, the limit binds
        u, u_ref = mpc.control(x, x_ref), ref.control(x, x_ref)
        assert mpc.status in ("solved", "solved_inaccurate")
        np.testing.assert_allclose(u, u_ref, atol=10 * tol(name))


def _same_answers(name):
    """How equal two controllers' answers must be: to the bit, except ProxQP's, which move
    in the last digits from one instance to another (a fresh one and a used-then-reset one
    too: about 1e-9 in u* over a lander trial), held to 1e-12 here."""
    if name == "proxqp":
        return functools.partial(np.testing.assert_allclose, rtol=0, atol=1e-12)
    return np.testing.assert_array_equal


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("bounds", [False, True], ids=["box", "state-bounds"])
def test_reset_forgets_the_warm_start(name, bounds):
    """After reset() a used controller answers exactly as a fresh one (resumed studies fly
    the same trials as uninterrupted ones)."""
    kw = dict(x_min=-0.5 * np.ones(nx), x_max=0.5 * np.ones(nx)) if bounds else {}
    fresh = MPC(lander_like(), Q, R, 15, U_MIN, U_MAX, solver=name, shortcut=False, **kw)
    used = MPC(lander_like(), Q, R, 15, U_MIN, U_MAX, solver=name, shortcut=False, **kw)
    scale = 0.3 if bounds else 1.0  # inside the state box (ADMM/proximal solvers are slow
    # to certify a violated soft box; that case has its own tests)
    for x in states(scale, n=4, seed=11):
        used.control(x, np.full(nx, 0.1))
    used.reset()
    same = _same_answers(name)
    for x in states(scale, n=4, seed=3):
        same(used.control(x, np.zeros(nx)), fresh.control(x, np.zeros(nx)))


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("bounds", [False, True], ids=["box", "state-bounds"])
def test_a_spawned_controller_answers_as_a_fresh_one(name, bounds):
    """spawn() gives a second, independent controller of the same problem (the study flies
    a block's trials at once, each with its own): interleaved use does not mix their warm
    starts, and each answers exactly as a fresh MPC."""
    kw = dict(x_min=-0.5 * np.ones(nx), x_max=0.5 * np.ones(nx), du_max=0.3) if bounds else {}
    used = MPC(lander_like(), Q, R, 15, U_MIN, U_MAX, solver=name, shortcut=False, **kw)
    for x in states(0.3, n=3, seed=11):
        used.control(x, np.full(nx, 0.1))
    spawned = used.spawn()
    if name.startswith("cvxpy-"):
        assert spawned is None  # the CVXPY forms do not spawn (their trials wait their turn)
        return
    fresh = MPC(lander_like(), Q, R, 15, U_MIN, U_MAX, solver=name, shortcut=False, **kw)
    used.reset()
    twin = MPC(lander_like(), Q, R, 15, U_MIN, U_MAX, solver=name, shortcut=False, **kw)
    same = _same_answers(name)
    for x, y in zip(states(0.3, n=4, seed=3), states(0.3, n=4, seed=5)):
        same(spawned.control(x, np.zeros(nx)), fresh.control(x, np.zeros(nx)))
        same(used.control(y, np.zeros(nx)), twin.control(y, np.zeros(nx)))


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("du", [False, True], ids=["no-rate", "rate"])
def test_agrees_with_the_reference_state_bounds_and_rate(name, du):
    ref = reference("lander", 15, True, du)
    kw = dict(x_min=-0.5 * np.ones(nx), x_max=0.5 * np.ones(nx), du_max=0.3 if du else None)
    mpc = MPC(lander_like(), Q, R, 15, U_MIN, U_MAX, solver=name, **kw)
    assert mpc.form == ("cvxpy" if name.startswith("cvxpy-") else "sparse")
    ref.reset()
    x_ref = np.zeros(nx)
    for x in states(0.3):  # successive calls, so the rate limit binds against the last input
        u, u_ref = mpc.control(x, x_ref), ref.control(x, x_ref)
        np.testing.assert_allclose(u, u_ref, atol=10 * tol(name))
        assert mpc.x_plan.shape == (16, nx) and mpc.u_plan.shape == (15, nu)


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("shortcut", [True, False], ids=["shortcut", "solver"])
def test_unconstrained_with_dare_terminal_is_lqr(name, shortcut):
    model = lander_like()
    K, _ = lqr(model.A, model.B, Q, R)
    K_ctrl, _, _ = control.dlqr(model.A, model.B, Q, R)
    mpc = MPC(model, Q, R, 10, -1e6, 1e6, solver=name, shortcut=shortcut)
    x = np.random.default_rng(3).standard_normal(nx)
    u = mpc.control(x, np.zeros(nx))
    atol = 1e-6 if shortcut or name not in TOL else 1e-6 + tol(name)
    np.testing.assert_allclose(u, -K @ x, atol=atol)
    np.testing.assert_allclose(u, -K_ctrl @ x, atol=atol)
    if shortcut and not name.startswith("cvxpy-"):
        assert mpc.iterations == 0  # no solver call


@pytest.mark.parametrize("name", BACKENDS)
def test_at_the_reference_the_steady_input_comes_out(name):
    base = lander_like()
    u_ss = np.array([0.4, -0.2])
    x_ref = np.random.default_rng(2).standard_normal(nx)
    c = (np.eye(nx) - base.A) @ x_ref - base.B @ u_ss
    mpc = MPC(lander_like(c), Q, R, 20, U_MIN, U_MAX, solver=name)
    np.testing.assert_allclose(mpc.control(x_ref, x_ref), u_ss, atol=tol(name))
    np.testing.assert_allclose(mpc.x_plan, np.tile(x_ref, (21, 1)), atol=10 * tol(name))


@pytest.mark.parametrize("name", BACKENDS)
def test_soft_state_bounds_violated_give_a_finite_input_and_a_slack(name):
    # ADMM converges slowly with a large exact-penalty weight: a smaller one for OSQP
    weight = 1e2 if "osqp" in name else 1e3
    mpc = MPC(
        lander_like(),
        Q,
        R,
        10,
        U_MIN,
        U_MAX,
        x_min=-0.2,
        x_max=0.2,
        solver=name,
        slack_weight=weight,
    )
    x = np.array([1.0, -1.0, 0.5, 0.0, 0.0, 0.0])  # outside the box, cannot return in 1 step
    u = mpc.control(x, np.zeros(nx))
    assert np.all(np.isfinite(u)) and not mpc.used_fallback
    assert mpc.slack.shape == (10, nx)
    assert mpc.max_slack > 0.1


@pytest.mark.parametrize("name", BACKENDS)
def test_hard_state_bounds_violated_report_infeasible_and_fall_back(name):
    model = lander_like()
    mpc = MPC(model, Q, R, 10, U_MIN, U_MAX, x_min=-0.2, x_max=0.2, soft_state=False, solver=name)
    x = np.array([1.0, -1.0, 0.5, 0.0, 0.0, 0.0])
    u = mpc.control(x, np.zeros(nx))
    lqr_u = np.clip(-lqr(model.A, model.B, Q, R)[0] @ x, U_MIN, U_MAX)
    np.testing.assert_allclose(u, lqr_u, atol=1e-12)
    assert mpc.used_fallback and mpc.u_plan is None
    expected = "infeasible" if name in REPORTS_INFEASIBLE else mpc.status
    assert mpc.status == expected != "solved"
    assert mpc.fallback_counts == {mpc.status: 1}


@pytest.mark.parametrize("name", BACKENDS)
def test_warm_start_equals_cold_in_closed_loop(name):
    model = random_model(4)
    warm = MPC(model, Q, R, 15, U_MIN, U_MAX, solver=name)
    x, x_ref = 2.0 * np.ones(nx), np.zeros(nx)
    for _ in range(6):
        u = warm.control(x, x_ref)
        cold = MPC(model, Q, R, 15, U_MIN, U_MAX, solver=name)  # fresh: parametric == new
        np.testing.assert_allclose(u, cold.control(x, x_ref), atol=tol(name))
        x = model.step(x, u)


@pytest.mark.parametrize("name", BACKENDS)
def test_a_changed_reference_equals_a_fresh_controller(name):
    model = random_model(5)
    mpc = MPC(model, Q, R, 12, U_MIN, U_MAX, x_max=3.0, solver=name)
    x = np.ones(nx)
    mpc.control(x, np.zeros(nx))
    x_ref = 0.5 * np.ones(nx)
    fresh = MPC(model, Q, R, 12, U_MIN, U_MAX, x_max=3.0, solver=name)
    np.testing.assert_allclose(mpc.control(x, x_ref), fresh.control(x, x_ref), atol=tol(name))


def test_reference_problem_is_dpp():
    for du, bounds in ((None, {}), (0.2, dict(x_min=-1.0, x_max=1.0))):
        mpc = MPC(lander_like(), Q, R, 8, U_MIN, U_MAX, du_max=du, solver=REFERENCE, **bounds)
        assert mpc._cvx.problem.is_dpp()


def test_terminal_options():
    model = lander_like()
    x = 0.1 * np.ones(nx)
    none = MPC(model, Q, R, 8, -1e6, 1e6, terminal=None, solver="daqp").control(x, 0 * x)
    ref = MPC(model, Q, R, 8, -1e6, 1e6, terminal=None, solver=REFERENCE).control(x, 0 * x)
    np.testing.assert_allclose(none, ref, atol=1e-6)
    P = lqr(model.A, model.B, Q, R)[1]
    given = MPC(model, Q, R, 8, -1e6, 1e6, terminal=P, solver="daqp").control(x, 0 * x)
    dare = MPC(model, Q, R, 8, -1e6, 1e6, solver="daqp").control(x, 0 * x)
    np.testing.assert_allclose(given, dare, atol=1e-12)


def test_time_budget_exceeded_falls_back():
    mpc = MPC(lander_like(), Q, R, 10, U_MIN, U_MAX, solver="daqp", time_budget=1e-12)
    u = mpc.control(3 * np.ones(nx), np.zeros(nx))
    assert mpc.status == "time_limit" and mpc.used_fallback and np.all(np.isfinite(u))


def test_solver_error_falls_back(monkeypatch):
    mpc = MPC(lander_like(), Q, R, 10, U_MIN, U_MAX, solver="daqp")

    def broken():
        raise solvers.SolverError("boom")

    monkeypatch.setattr(mpc._backend, "solve", broken)
    mpc.control(3 * np.ones(nx), np.zeros(nx))
    mpc.control(3 * np.ones(nx), np.zeros(nx))
    assert mpc.status == "error" and mpc.fallback_counts == {"error": 2}
    mpc.reset()
    assert mpc.fallback_counts == {} and mpc.status == "not-run"


def test_never_nan_even_when_the_fallback_fails(monkeypatch):
    class NaNController:
        def control(self, x, x_ref):
            return np.full(nu, np.nan)

    mpc = MPC(
        lander_like(),
        Q,
        R,
        10,
        U_MIN,
        U_MAX,
        x_max=0.1,
        soft_state=False,
        solver="daqp",
        fallback=NaNController(),
    )
    u = mpc.control(np.ones(nx), np.zeros(nx))
    np.testing.assert_array_equal(u, np.zeros(nu))  # u_ss clipped to the box


def test_non_finite_solution_falls_back(monkeypatch):
    mpc = MPC(lander_like(), Q, R, 10, U_MIN, U_MAX, solver="daqp")
    real = mpc._backend.solve

    def nan_solution():
        res = real()
        res.x[:] = np.inf
        return res

    monkeypatch.setattr(mpc._backend, "solve", nan_solution)
    u = mpc.control(3 * np.ones(nx), np.zeros(nx))
    assert mpc.status == "non_finite" and np.all(np.isfinite(u))


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(model="A"), TypeError, "model must be a LinearModel"),
        (dict(Q=np.eye(3)), DimensionError, r"Q must have shape \(6, 6\)"),
        (dict(R=-np.eye(2)), ArgumentError, "R must be positive definite"),
        (dict(horizon=0), ArgumentError, r"`horizon == 0`, must be >= 1"),
        (dict(horizon=2.5), ArgumentError, "horizon must be an integer"),
        (dict(u_min=2.0), ArgumentError, "u_min must be <= u_max"),
        (dict(u_max=np.ones(3)), DimensionError, r"u_max must have shape \(2,\)"),
        (dict(x_min=1.0, x_max=0.0), ArgumentError, "x_min must be <= x_max"),
        (dict(du_max=0.0), ArgumentError, "du_max must be > 0"),
        (dict(terminal="lqr"), ArgumentError, "terminal must be 'dare', None or"),
        (dict(terminal=np.eye(2)), DimensionError, r"terminal must have shape \(6, 6\)"),
        (dict(slack_weight=0.0), ArgumentError, r"`slack_weight == 0.0`, must be > 0"),
        (dict(time_budget=-1.0), ArgumentError, r"`time_budget == -1.0`, must be > 0"),
        (dict(fallback=object()), TypeError, "fallback must have a control"),
        (dict(solver="nope"), solvers.SolverNotFound, "'nope' is not available"),
    ],
)
def test_bad_arguments_raise(kwargs, exc, match):
    args = (
        dict(model=lander_like(), Q=Q, R=R, horizon=5, u_min=U_MIN, u_max=U_MAX, solver="daqp")
        | kwargs
    )
    with pytest.raises(exc, match=match):
        MPC(**args)


@pytest.mark.parametrize(
    "x, x_ref, exc, match",
    [
        (np.zeros(5), np.zeros(nx), DimensionError, r"x must have shape \(6,\)"),
        (np.zeros(nx), np.zeros(5), DimensionError, r"x_ref must have shape \(6,\)"),
        (np.full(nx, np.nan), np.zeros(nx), ArgumentError, "x must be finite"),
        (np.zeros(nx), np.full(nx, np.inf), ArgumentError, "x_ref must be finite"),
    ],
)
def test_bad_states_raise(x, x_ref, exc, match):
    mpc = MPC(lander_like(), Q, R, 5, U_MIN, U_MAX, solver="daqp")
    with pytest.raises(exc, match=match):
        mpc.control(x, x_ref)
