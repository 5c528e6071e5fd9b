"""``scenarios.cartpole.CartPole``: Gymnasium's checker and conventions, seeding, exact and
refused resets, the episode's rules and the refusal of bad arguments."""

import math
import pickle
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env, data_equivalence

from mpc_koopman.core.errors import ArgumentError, DimensionError
from scenarios.cartpole import ENV_ID, SWING_UP_ENV_ID, CartPole, EpisodeEnded
from scenarios.cartpole.constants import DT, GOAL_X, STOP_X, THETA_LIMIT, X_LIMIT

TASKS = ["balance", "swing-up"]


def run(env, seed, actions, options=None):
    """(reset output, [step outputs]) under ``actions`` (stopping where the episode ends)."""
    first = env.reset(seed=seed, options=options)
    out = []
    for a in actions:
        out.append(env.step(np.array([a])))
        if out[-1][2] or out[-1][3]:
            break
    return first, out


@pytest.mark.parametrize("task", TASKS)
def test_gymnasium_env_checker(task):
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*observation space (min|max)imum value")
        check_env(CartPole(task=task), skip_render_check=True)


@pytest.mark.parametrize("env_id, task", [(ENV_ID, "balance"), (SWING_UP_ENV_ID, "swing-up")])
def test_registered_ids_make_the_tasks(env_id, task):
    env = gymnasium.make(env_id)
    assert isinstance(env.unwrapped, CartPole) and env.unwrapped.task == task
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4,) and obs.dtype == np.float64
    env.close()


@pytest.mark.parametrize("task", TASKS)
def test_the_seed_determines_the_episode(task):
    actions = np.sin(0.3 * np.arange(80))
    a, b = CartPole(task=task), CartPole(task=task)
    first = run(a, 5, actions)
    assert data_equivalence(first, run(b, 5, actions), exact=True)
    run(a, 6, actions)                                      # another episode in between
    assert data_equivalence(first, run(a, 5, actions), exact=True)
    assert not data_equivalence(first, run(a, 6, actions), exact=True)
    again = pickle.loads(pickle.dumps(a))
    assert data_equivalence(run(again, 5, actions), first, exact=True)


def test_the_drawn_starts_are_gymnasiums():
    for task, centre in (("balance", 0.0), ("swing-up", math.pi)):
        env = CartPole(task=task)
        starts = np.array([env.reset(seed=s)[0] for s in range(200)])
        assert np.all(np.abs(starts - [0.0, 0.0, centre, 0.0]) <= 0.05)
        assert np.all(np.abs(starts - [0.0, 0.0, centre, 0.0]).max(axis=0) > 0.04)
    assert np.all(CartPole(start_noise=0.0).reset(seed=1)[0] == 0.0)


def test_a_given_start_is_exact_and_leaves_the_draws_as_they_were():
    env = CartPole()
    state = np.array([0.123456789, -1.5, 0.2, 3.25])
    obs, info = env.reset(seed=3, options={"state": state})
    np.testing.assert_array_equal(obs, state)
    assert env.physics.state == tuple(state) and info["outcome"] is None
    env.reset(seed=3, options={"state": None})
    drawn = env.np_random.random()
    env.reset(seed=3, options={"state": state})
    assert env.np_random.random() == drawn


@pytest.mark.parametrize(
    "state, match",
    [
        ([np.nan, 0, 0, 0], r"options\['state'\]"),
        ([0, np.inf, 0, 0], r"options\['state'\]"),
        ([X_LIMIT, 0, 0, 0], r"options\['state'\]\[0\] \(x\) == 2.4, must be in \(-2.4, 2.4\)"),
        ([0, 10.5, 0, 0], r"\[1\] \(x_dot\) == 10.5, must be in \[-10, 10\]"),
        ([0, 0, 7.0, 0], r"\[2\] \(theta\) == 7.0, must be in \[-6.283, 6.283\]"),
        ([0, 0, 0, -21.0], r"\[3\] \(theta_dot\) == -21.0, must be in \[-20, 20\]"),
    ],
)
def test_bad_start_states_are_refused_by_name(state, match):
    env = CartPole()
    env.reset(seed=0)
    with pytest.raises(ArgumentError, match=match):
        env.reset(options={"state": state})
    with pytest.raises(ResetNeeded):                        # no episode is running
        env.step(np.zeros(1))


def test_bad_reset_arguments_are_refused():
    env = CartPole()
    with pytest.raises(DimensionError, match="shape"):
        env.reset(options={"state": [0.0, 0.0, 0.0]})
    with pytest.raises(ArgumentError, match="options must be a dict"):
        env.reset(options=[0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ArgumentError, match="'state' only"):
        env.reset(options={"start": [0.0] * 4})
    with pytest.raises(ArgumentError, match="seed"):
        env.reset(seed=-1)
    with pytest.raises(ArgumentError, match="numeric"):
        env.reset(options={"state": "up"})


def test_without_a_bound_a_start_may_lie_up_to_the_stops():
    env = CartPole(x_limit=None)
    obs, info = env.reset(options={"state": [STOP_X, 0, 0, 0]})
    assert obs[0] == STOP_X and info["at_stop"]
    with pytest.raises(ArgumentError, match=r"must be in \[-2.6, 2.6\]"):
        env.reset(options={"state": [STOP_X + 0.01, 0, 0, 0]})


def test_conventions_positive_input_pushes_toward_plus_x():
    env = CartPole()
    env.reset(options={"state": [0.0, 0.0, 0.0, 0.0]})
    for _ in range(5):
        obs, _, _, _, info = env.step(np.array([1.0]))
    x, x_dot, theta, theta_dot = obs
    assert x > 0 and x_dot > 0 and info["force"] == 10.0
    assert theta < 0 and theta_dot < 0                      # the pole lags: it leans to -x


def test_conventions_theta_is_positive_leaning_toward_plus_x():
    env = CartPole()
    env.reset(options={"state": [0.0, 0.0, 0.05, 0.0]})
    pole = env.physics.pole
    assert pole.position.x > env.physics.cart.position.x    # the pole's centre is to +x
    obs, *_ = env.step(np.zeros(1))
    assert obs[2] > 0.05 and obs[3] > 0                     # and it falls on that way
    assert obs[0] < 0                                       # pushing the cart back


def test_inputs_are_clipped_to_the_force_bound():
    runs = [run(CartPole(), 0, [u] * 10) for u in (1.0, 7.5)]
    assert data_equivalence(runs[0], runs[1], exact=True)
    env = CartPole()
    env.reset(seed=0)
    assert env.step([-3.0])[4]["force"] == -10.0            # a list works too


def test_balance_crashes_beyond_12_degrees():
    env = CartPole()
    env.reset(options={"state": [0.0, 0.0, 0.15, 0.0]})
    info, steps = {}, 0
    while not info.get("outcome"):
        obs, reward, terminated, _, info = env.step(np.zeros(1))
        steps += 1
    assert info["outcome"] == "crash" and terminated and abs(obs[2]) > THETA_LIMIT
    assert reward < -99
    with pytest.raises(EpisodeEnded, match="crash"):
        env.step(np.zeros(1))


def test_swing_up_has_no_angle_bound_and_bounds_the_cart():
    env = CartPole(task="swing-up")
    env.reset(options={"state": [0.0, 0.0, 0.3, 0.0]})
    for _ in range(100):                                    # the pole falls through hanging
        _, _, terminated, _, info = env.step(np.zeros(1))
        assert not terminated
    env.reset(options={"state": [2.3, 2.0, math.pi, 0.0]})
    info = {}
    while not info.get("outcome"):
        obs, _, _, _, info = env.step(np.zeros(1))
    assert info["outcome"] == "out_of_bounds" and obs[0] > X_LIMIT


def test_success_needs_the_test_held_for_its_steps():
    env = CartPole()
    goal = np.array([GOAL_X, 0.0, 0.0, 0.0])                # an equilibrium: it stays there
    env.reset(options={"state": goal})
    hold = env.success_test.hold_steps
    for k in range(1, hold + 1):
        obs, reward, terminated, _, info = env.step(np.zeros(1))
        assert info["held"] == k and terminated == (k == hold)
    assert info["outcome"] == "success" and reward == pytest.approx(100.0)
    env.reset(options={"state": [GOAL_X, 0.0, 0.0, 0.0]})
    env.step(np.zeros(1))
    _, _, _, _, info = env.step(np.array([1.0]))            # a kick breaks the streak
    for _ in range(5):
        _, _, _, _, info = env.step(np.zeros(1))
    assert info["held"] < 7


def test_timeout_and_reward():
    env = CartPole(max_steps=3, goal=0.5)
    env.reset(options={"state": [0.0, 0.0, 0.0, 0.0]})
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(np.zeros(1))
        assert reward == pytest.approx(-DT * (abs(obs[0] - 0.5) + 1.0 - math.cos(obs[2])))
    assert truncated and not terminated and info["outcome"] == "timeout"


def test_a_step_before_reset_is_refused():
    with pytest.raises(ResetNeeded):
        CartPole().step(np.zeros(1))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"task": "juggle"}, "task must be one of"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"goal": 2.4}, r"goal == 2.4`, must lie inside the bound, \|goal\| < 2.4"),
        ({"goal": float("nan")}, "goal"),
        ({"goal": 2.5, "x_limit": None}, None),
        ({"x_limit": 0.5}, "x_limit == 0.5`, must be > 0.5"),
        ({"x_limit": 2.6}, "must be < 2.6"),
        ({"start_noise": -1.0}, "start_noise"),
        ({"start_noise": 11.0}, "start_noise"),
        ({"max_steps": 0}, "max_steps"),
        ({"max_steps": 2.5}, "max_steps must be an integer"),
    ],
)
def test_bad_arguments_are_refused_by_name(kwargs, match):
    if match is None:
        assert CartPole(**kwargs).goal == kwargs["goal"]
        return
    with pytest.raises(ArgumentError, match=match):
        CartPole(**kwargs)


@pytest.mark.parametrize("action", [[np.nan], [np.inf], np.zeros(2), np.zeros((1, 1))])
def test_bad_actions_are_refused(action):
    env = CartPole()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.asarray(action))
