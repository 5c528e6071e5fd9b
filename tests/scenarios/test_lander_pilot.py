"""The heuristic pilot flies the paper's task; the task describes the scenario."""

import numpy as np
import pytest

from mpc_koopman.core.task import Task
from scenarios.lunar_lander import LunarLander, Pilot, SuccessTest, make_task, pilot


def fly(env, policy, seed, n=1000):
    obs, _ = env.reset(seed=seed)
    for _ in range(n):
        obs, _, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            return info["outcome"]
    return None


def test_pilot_reaches_the_goal_reliably():
    env = LunarLander()                 # default dispersion, push and start noise
    outcomes = [fly(env, pilot, seed) for seed in range(20)]
    assert outcomes.count("success") >= 19, outcomes


@pytest.mark.parametrize("seed", [0, 1])
def test_pilot_holds_the_goal(seed):
    env = LunarLander(success_dist=1e-9)                  # never ends on success
    test = SuccessTest()
    obs, _ = env.reset(seed=seed)
    held = []
    for _ in range(600):
        obs, _, terminated, truncated, _ = env.step(pilot(obs))
        assert not terminated
        held.append(test(obs))
    assert np.mean(held[300:]) > 0.8


def test_pilot_output():
    u = Pilot(goal=(4.0, 8.0))(np.array([10.0, 13.0, 0.0, 0.0, 0.0, 0.0]))
    assert u.shape == (2,) and np.all(np.abs(u) <= 1)


def test_make_task():
    task = make_task()
    assert isinstance(task, Task) and task.name == "lunar_lander"
    assert task.nx == 6 and task.nu == 2
    np.testing.assert_array_equal(task.x_goal, [10, 6, 0, 0, 0, 0])
    np.testing.assert_array_equal(task.Q, np.eye(6))
    np.testing.assert_array_equal(task.R, np.eye(2))
    np.testing.assert_array_equal(task.u_min, [-1, -1])
    np.testing.assert_array_equal(task.u_max, [1, 1])
    np.testing.assert_array_equal(task.dead_low, [-np.inf, -0.5])
    np.testing.assert_array_equal(task.dead_high, [0.0, 0.5])
    assert task.dt == 0.02 and task.plane == (0, 1)
    np.testing.assert_allclose(task.box, [[0, 20], [0, 40 / 3]])
    assert task.success(task.x_goal) and not task.success([10, 6, 0, 1.5, 0, 0])
    env = task.make_env(initial_push=0.0)
    assert isinstance(env, LunarLander) and env.goal == (10.0, 6.0)


def test_make_task_other_goal():
    task = make_task(goal=(12.0, 8.0))
    assert task.make_env().goal == (12.0, 8.0) and task.pilot.goal == (12.0, 8.0)
    assert fly(task.make_env(), task.pilot, seed=3) == "success"


@pytest.mark.parametrize("state, ok", [
    ([10.5, 6.5, 0.0, 0.9, -0.9, 0.29], True), ([10.7, 6.7, 0, 0, 0, 0], False),
    ([10, 6, 0, 0, 1.0, 0], False), ([10, 6, 0, 0, 0, -0.3], False),
])
def test_success_test(state, ok):
    assert SuccessTest()(state) is ok
