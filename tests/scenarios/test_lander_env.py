"""The lander as a Gymnasium environment: API, episode rules, determinism, bad input."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env

from scenarios.lunar_lander import ENV_ID, LunarLander
from scenarios.lunar_lander.constants import DT, START_X, START_Y

HIGH = [10.0, 10.0, 0.0, 0.0, 0.0, 0.0]


def rollout(env, seed, n=200, action_seed=3):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rng = np.random.default_rng(action_seed)
    for _ in range(n):
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2))
        out.append(obs)
        if terminated or truncated:
            break
    return np.array(out)


@pytest.mark.filterwarnings("ignore:.*infinity:UserWarning")
@pytest.mark.parametrize("make", [LunarLander, lambda: gym.make(ENV_ID).unwrapped],
                         ids=["class", "registered"])
def test_check_env(make):
    check_env(make(), skip_render_check=True)


def test_registered_id():
    env = gym.make(ENV_ID, initial_push=0.0)
    assert isinstance(env.unwrapped, LunarLander) and env.unwrapped.initial_push == 0.0


def test_spaces_and_first_observation():
    env = LunarLander(start_noise=0.0, initial_push=0.0)
    obs, info = env.reset(seed=0)
    assert env.observation_space.shape == (6,) and env.action_space.shape == (2,)
    assert obs.dtype == np.float64
    np.testing.assert_array_equal(obs, [START_X, START_Y, 0, 0, 0, 0])
    assert info == {"legs": (False, False), "outcome": None, "engine": (0.0, 0.0)}


def test_same_seed_same_trajectory_bit_for_bit():
    a, b = rollout(LunarLander(), 11), rollout(LunarLander(), 11)
    assert a.shape == b.shape and np.array_equal(a, b)
    assert not np.array_equal(a[0], rollout(LunarLander(), 12)[0])


@pytest.mark.parametrize("seed", [0, 1])
def test_an_episode_does_not_depend_on_the_one_before(seed):
    """A reused environment flies an episode exactly as a fresh one (the study reuses them).
    A crash's last contact correction once leaked into the next episode's first step."""
    used = LunarLander()
    used.reset(seed=seed)
    terminated = False
    while not terminated:  # engines off: fall and crash
        _, _, terminated, _, info = used.step(np.array([-1.0, 0.0]))
    assert info["outcome"] == "crash"
    assert np.array_equal(rollout(used, 11), rollout(LunarLander(), 11))


def test_start_noise_and_push_within_their_ranges():
    env = LunarLander()
    total_mass = env.physics.mass + sum(leg.mass for leg in env.physics.legs)
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        assert abs(obs[0] - START_X) <= 0.2 and abs(obs[1] - START_Y) <= 0.2
        assert abs(obs[2]) <= 0.05 and obs[5] == 0.0
        assert np.all(np.abs(obs[3:5]) <= 1000 * DT / total_mass)


def test_switching_one_randomness_off_keeps_the_others():
    pushed, _ = LunarLander(start_noise=0.0).reset(seed=5)
    noisy, _ = LunarLander(initial_push=0.0).reset(seed=5)
    both, _ = LunarLander().reset(seed=5)
    np.testing.assert_array_equal(both[:3], noisy[:3])
    np.testing.assert_array_equal(both[3:], pushed[3:])


def test_reset_to_a_state_exactly():
    state = [5.0, 8.0, 0.3, 1.0, -2.0, 0.5]
    obs, _ = LunarLander().reset(seed=0, options={"state": state})
    np.testing.assert_array_equal(obs, state)


def test_pickle_round_trip_mid_episode():
    """A pickled env carries on the same episode; pymunk does not pickle Chipmunk's cached
    solver impulses, so it agrees within millimetres rather than bit for bit."""
    env = LunarLander()
    env.reset(seed=4)
    for _ in range(20):
        env.step(np.array([0.8, 0.7]))
    copy = pickle.loads(pickle.dumps(env))
    for _ in range(30):
        a = np.array([0.6, -0.9])
        np.testing.assert_allclose(env.step(a)[0], copy.step(a)[0], atol=0.01)
    assert copy.steps == env.steps and copy.terrain[1].tolist() == env.terrain[1].tolist()


# -- bad input --------------------------------------------------------------------------------
@pytest.mark.parametrize("action, match", [
    (np.zeros(3), r"action must have shape \(2,\), got \(3,\)"),
    (np.zeros((2, 1)), r"action must have shape \(2,\), got \(2, 1\)"),
    (0.5, r"action must have shape \(2,\), got \(\)"),
    ([1.0], r"action must have shape \(2,\), got \(1,\)"),
    (np.array([np.nan, 0.0]), r"action must be finite, found nan at index \(0,\)"),
    (np.array([0.0, np.inf]), r"action must be finite, found inf at index \(1,\)"),
    ([0.0, -np.inf], r"action must be finite"),
    ("go", r"action must be a numeric array"),
], ids=["3", "2x1", "scalar", "list1", "nan", "inf", "list-inf", "str"])
def test_bad_action_raises(action, match):
    env = LunarLander()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_out_of_range_actions_are_clipped():
    env_a, env_b = LunarLander(), LunarLander()
    env_a.reset(seed=2)
    env_b.reset(seed=2)
    for big, clipped in [((5.0, -7.0), (1.0, -1.0)), ((-3.0, 2.0), (-1.0, 1.0))]:
        a = env_a.step(np.array(big))
        b = env_b.step(clipped)                 # a list works too
        np.testing.assert_array_equal(a[0], b[0])
        assert a[4]["engine"] == b[4]["engine"]


def test_step_before_reset():
    with pytest.raises(ResetNeeded, match="reset"):
        LunarLander().step(np.zeros(2))


@pytest.mark.parametrize("kwargs, match", [
    ({"dispersion": -1.0}, "dispersion"), ({"wind": float("nan")}, "wind"),
    ({"goal_radius": 0.0}, "goal_radius"), ({"max_steps": 0}, "max_steps"),
    ({"max_steps": 2.5}, "max_steps"), ({"crash_on": ("feet",)}, "crash_on"),
    ({"goal": (1.0, 2.0, 3.0)}, "goal"), ({"render_mode": "ascii"}, "render_mode"),
    ({"success_omega": -0.1}, "success_omega"),
])
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LunarLander(**kwargs)


def test_bad_options():
    env = LunarLander()
    with pytest.raises(ValueError, match=r"options\['state'\] must have shape \(6,\)"):
        env.reset(options={"state": [1.0, 2.0]})
    with pytest.raises(ValueError, match="options may hold 'state' only"):
        env.reset(options={"start": [1.0] * 6})


# -- episode rules --------------------------------------------------------------------------
def run_until_done(env, state, action=(0.0, 0.0), n=500):
    env.reset(seed=0, options={"state": state})
    for _ in range(n):
        obs, reward, terminated, truncated, info = env.step(np.array(action))
        if terminated or truncated:
            return obs, reward, terminated, truncated, info
    raise AssertionError("episode did not end")


@pytest.mark.parametrize("state, outcome, terminated", [
    ([10.0, 6.0, 0.0, 0.0, 0.0, 0.0], "success", True),
    ([10.0, 5.0, 0.0, 0.0, -3.0, 0.0], "crash", True),
    ([0.3, 10.0, 0.0, -5.0, 0.0, 0.0], "out_of_bounds", True),
    ([19.7, 10.0, 0.0, 5.0, 0.0, 0.0], "out_of_bounds", True),
], ids=["success", "crash", "left", "right"])
def test_outcomes(state, outcome, terminated):
    obs, reward, term, trunc, info = run_until_done(LunarLander(), state)
    assert info["outcome"] == outcome and term is terminated and not trunc
    assert reward == pytest.approx((100.0 if outcome == "success" else -100.0)
                                   - DT * np.hypot(obs[0] - 10, obs[1] - 6))


def test_timeout_truncates():
    env = LunarLander(max_steps=5)
    _, _, term, trunc, info = run_until_done(env, HIGH)
    assert trunc and not term and info["outcome"] == "timeout" and env.steps == 5


def test_success_needs_slow_flight():
    env = LunarLander()
    env.reset(seed=0, options={"state": [10.0, 6.0, 0.0, 2.0, 0.0, 0.0]})
    assert env.step(np.zeros(2))[4]["outcome"] is None


def test_legs_crash_by_default_not_in_the_originals_rule():
    falling = [10.0, 3.84, 0.0, 0.0, 0.0, 0.0]          # feet 6 cm above the pad
    *_, info = run_until_done(LunarLander(), falling)
    assert info["outcome"] == "crash" and any(info["legs"])
    env = LunarLander(crash_on=("hull",))
    env.reset(seed=0, options={"state": falling})
    for _ in range(50):
        *_, info = env.step(np.zeros(2))
        if any(info["legs"]):
            break
    assert any(info["legs"]) and info["outcome"] is None and not env.physics.hull_contact


def test_reward_is_minus_distance_times_dt():
    env = LunarLander()
    env.reset(seed=0, options={"state": HIGH})
    obs, reward, *_ = env.step(np.zeros(2))
    assert reward == pytest.approx(-DT * np.hypot(obs[0] - 10.0, obs[1] - 6.0))


def test_info_engine_powers():
    env = LunarLander()
    env.reset(seed=0, options={"state": HIGH})
    info = env.step(np.array([0.5, -0.8]))[4]
    assert info["engine"] == pytest.approx((0.75, -0.8))
    assert info["legs"] == (False, False)


def test_wind_blows_and_stays_deterministic():
    calm = rollout(LunarLander(), 7, n=100)
    windy = rollout(LunarLander(wind=1.0, turbulence=1.0), 7, n=100)
    again = rollout(LunarLander(wind=1.0, turbulence=1.0), 7, n=100)
    np.testing.assert_array_equal(calm[0], windy[0])
    assert not np.array_equal(calm, windy) and np.array_equal(windy, again)
