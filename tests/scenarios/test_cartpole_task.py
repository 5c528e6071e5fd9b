"""The cart-pole's tasks, success tests and heuristic pilots.

Measured (``tests/scenarios/test_cartpole_task.py::test_each_pilot_flies_its_task`` asserts it): from
the first 100 seeds, each pilot succeeds in 100 % of the episodes, at Gymnasium's start
noise (+-0.05) and at four times it (+-0.2): balance in 4.9 s on average (at most 5.4 s and
6.9 s), swing-up in 5.2 s and 5.4 s (at most 5.9 s and 6.2 s), the success test's hold
included. At ten times the noise (+-0.5, where many starts lean past the balance task's 12
degrees already) balance succeeds from 39 % of them and swing-up from 100 %.
"""

import math

import numpy as np
import pytest

import scenarios
from mpc_koopman.core.errors import ArgumentError
from scenarios.cartpole import BalancePilot, SuccessTest, SwingUpPilot, make_task
from scenarios.cartpole.constants import GOAL_X, TASKS
from scenarios.cartpole.pilot import linearised
from scenarios.cartpole.success import wrap
from tests.cartpole_reference import rk4_step


def test_the_two_tasks():
    balance, swing = make_task(), make_task("swing-up")
    assert (balance.name, swing.name) == ("cartpole", "cartpole_swingup")
    np.testing.assert_array_equal(balance.x_goal, [GOAL_X, 0, 0, 0])
    np.testing.assert_array_equal(swing.x_goal, [0, 0, 0, 0])
    assert balance.make_env().task == "balance" and swing.make_env().task == "swing-up"
    assert isinstance(balance.pilot, BalancePilot) and isinstance(swing.pilot, SwingUpPilot)
    assert balance.extra["goal_radius"] == balance.success.x
    other = make_task(goal=-0.5)
    assert other.make_env().goal == -0.5 and other.success.goal == -0.5
    assert other.pilot.goal == -0.5
    assert scenarios.get("cartpole_swingup").name == "cartpole_swingup"
    with pytest.raises(ArgumentError, match="kind must be one of"):
        make_task("juggle")
    with pytest.raises(ArgumentError, match="goal"):
        make_task(goal=3.0)


@pytest.mark.parametrize("kind", list(TASKS))
def test_the_success_test(kind):
    test = SuccessTest.of(kind)
    goal = np.array([test.goal, 0.0, 0.0, 0.0])
    assert test(goal) and test(goal + [0, 0, 2 * math.pi, 0])    # upright after a turn
    limits = (test.x, test.x_dot, test.theta, test.theta_dot)
    for i, limit in enumerate(limits):
        for side in (-1.0, 1.0):
            inside, edge = goal.copy(), goal.copy()
            inside[i] += side * 0.99 * limit
            edge[i] += side * 1.001 * limit
            assert test(inside) and not test(edge), (i, side)
    assert test.hold_steps == TASKS[kind]["hold_steps"]
    assert SuccessTest.of(kind, goal=0.3).goal == 0.3


def test_wrap():
    angles = np.array([0.0, math.pi, -math.pi, 2 * math.pi + 0.1, -2 * math.pi - 0.1, 3.0])
    np.testing.assert_allclose(wrap(angles), [0.0, -math.pi, -math.pi, 0.1, -0.1, 3.0],
                               atol=1e-12)


def test_the_linearisation_is_florians_at_upright():
    """:func:`linearised` against the analytic model's own one-step response (finite
    differences of the RK4 reference about upright)."""
    A, B = linearised()
    eps = 1e-6
    for i in range(4):
        e = np.zeros(4)
        e[i] = eps
        col = (rk4_step(e, 0.0) - rk4_step(-e, 0.0)) / (2 * eps)
        np.testing.assert_allclose(A[:, i], col, atol=1e-6)
    col = (rk4_step(np.zeros(4), 10.0 * eps) - rk4_step(np.zeros(4), -10.0 * eps)) / (2 * eps)
    np.testing.assert_allclose(B[:, 0], col, atol=1e-6)


@pytest.mark.parametrize("pilot", [BalancePilot(), SwingUpPilot()], ids=["balance", "swing-up"])
def test_the_pilots_are_vectorised(pilot):
    X = np.random.default_rng(0).uniform(-1, 1, (50, 4)) * [1.0, 2.0, math.pi, 5.0]
    U = pilot(X)
    assert U.shape == (50, 1) and np.all(np.abs(U) <= 1.0)
    for x, u in zip(X, U, strict=True):
        np.testing.assert_array_equal(pilot(x), u)
    np.testing.assert_array_equal(pilot.batch(X), U)      # the squad's entry point


def test_the_swing_up_pilot_pumps_energy_then_catches():
    pilot = SwingUpPilot()
    # hanging, swinging toward +x (theta falling below pi): the cart goes -x to pump
    assert pilot(np.array([0.0, 0.0, math.pi - 0.1, -1.0]))[0] < 0
    near = np.array([0.1, 0.0, 0.2, 0.0])                   # within the catch: the balance law
    np.testing.assert_array_equal(pilot(near), pilot.balance(near))


def fly(task, seed, **env_kw):
    env = task.make_env(**env_kw)
    obs, _ = env.reset(seed=seed)
    while True:
        obs, _, terminated, truncated, info = env.step(task.pilot(obs))
        if terminated or truncated:
            return info["outcome"], env.steps


@pytest.mark.parametrize("kind", list(TASKS))
@pytest.mark.parametrize("noise", [1.0, 4.0])
def test_each_pilot_flies_its_task(kind, noise):
    task = make_task(kind)
    results = [fly(task, seed, start_noise=noise) for seed in range(100)]
    assert all(outcome == "success" for outcome, _ in results), results
    assert max(steps for _, steps in results) * task.dt < 7.5
