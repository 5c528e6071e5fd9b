"""The vector lander (scenarios.lunar_lander.vector): Gymnasium's vector-env conventions, each
lander flying to the bit as it does alone, autoreset, bad input, close."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ClosedEnvironmentError, ResetNeeded
from gymnasium.spaces import Box
from gymnasium.vector import AutoresetMode

from mpc_koopman.core.errors import ArgumentError, DimensionError
from scenarios.lunar_lander import ENV_ID, LunarLander, LunarLanderVector
from scenarios.lunar_lander.constants import DT
from scenarios.lunar_lander.engines import engine_powers, main_power, side_power
from scenarios.lunar_lander.kernel import Spaces, batch_iterators

INFO_KEYS = ("legs", "outcome", "engine")


def actions(seed, n, kind="random"):
    """``n`` actions (n, 2): uniform random around a hover, or hard left (a quick crash)."""
    if kind == "crash":
        return np.tile([-1.0, -1.0], (n, 1))
    return np.random.default_rng(seed).uniform(-1, 1, (n, 2)) + [0.4, 0.0]


def fly_alone(env, seed, U, options=None):
    """Episodes of ``env`` under the actions ``U``, the first reset with ``seed``, the next
    without one (as an autoreset does); per step ``(obs, reward, term, trunc, info)``, and
    the reset's ``obs`` first in each episode."""
    obs, info = env.reset(seed=seed, options=options)
    out = [(obs, 0.0, False, False, info)]
    for u in U:
        if out[-1][2] or out[-1][3]:
            obs, info = env.reset()
            out.append((obs, 0.0, False, False, info))
            continue
        out.append(env.step(u))
    return out


def fly_together(vec, seeds, Us, options=None):
    """The same for every lander of ``vec`` at once: per lander its list of steps."""
    obs, infos = vec.reset(seed=seeds, options=options)
    rows = [[(obs[i], 0.0, False, False, _info(infos, i))] for i in range(vec.num_envs)]
    for t in range(len(Us[0])):
        obs, rewards, term, trunc, infos = vec.step(np.stack([U[t] for U in Us]))
        for i in range(vec.num_envs):
            rows[i].append((obs[i], rewards[i], term[i], trunc[i], _info(infos, i)))
    return rows


def _info(infos, i):
    return {k: (tuple(infos[k][i]) if k != "outcome" else infos[k][i]) for k in INFO_KEYS}


def assert_same_flights(alone, together):
    assert len(alone) == len(together)
    for t, (a, b) in enumerate(zip(alone, together)):
        obs_a, r_a, term_a, trunc_a, info_a = a
        obs_b, r_b, term_b, trunc_b, info_b = b
        assert obs_a.tobytes() == obs_b.tobytes(), f"step {t}: {obs_a} != {obs_b}"
        assert np.float64(r_a).tobytes() == np.float64(r_b).tobytes(), f"step {t}"
        assert (term_a, trunc_a) == (bool(term_b), bool(trunc_b)), f"step {t}"
        assert {k: info_a[k] for k in INFO_KEYS} == info_b, f"step {t}"


# -- conventions ------------------------------------------------------------------------------
def test_spaces_and_metadata():
    vec = LunarLanderVector(3)
    single = LunarLander()
    assert vec.num_envs == 3 and vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert vec.single_action_space == single.action_space
    assert vec.single_observation_space == single.observation_space
    assert vec.action_space == Box(-1.0, 1.0, (3, 2), np.float64)
    assert vec.observation_space == Box(-np.inf, np.inf, (3, 6), np.float64)
    obs, infos = vec.reset(seed=0)
    assert obs.shape == (3, 6) and obs.dtype == np.float64 and obs in vec.observation_space
    assert infos["outcome"].tolist() == [None] * 3 and infos["_outcome"].all()
    obs, rewards, term, trunc, infos = vec.step(vec.action_space.sample())
    assert obs.shape == (3, 6) and rewards.shape == term.shape == trunc.shape == (3,)
    assert term.dtype == trunc.dtype == np.bool_
    assert infos["legs"].shape == infos["engine"].shape == (3, 2)
    assert all(infos["_" + k].all() for k in INFO_KEYS)


def test_make_vec_through_the_registered_id():
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                       initial_push=0.0)
    assert isinstance(vec, LunarLanderVector) and vec.num_envs == 2
    obs, _ = vec.reset(seed=4)
    assert obs[0].tobytes() == LunarLander(initial_push=0.0).reset(seed=4)[0].tobytes()
    assert isinstance(gym.make_vec(ENV_ID, num_envs=2), LunarLanderVector)  # the default mode


def test_seeds_as_gymnasium_gives_them():
    """An int seed ``s`` gives lander ``i`` the seed ``s + i``; a list, one seed each."""
    vec = LunarLanderVector(3)
    for seed, each in ((7, [7, 8, 9]), ([3, 11, 0], [3, 11, 0])):
        obs, _ = vec.reset(seed=seed)
        for row, s in zip(obs, each):
            assert row.tobytes() == LunarLander().reset(seed=s)[0].tobytes()
    with_none, _ = vec.reset(seed=[5, None, None])
    assert with_none[0].tobytes() == LunarLander().reset(seed=5)[0].tobytes()


def test_engine_powers_are_the_single_rules_bit_for_bit():
    edges = [-2.0, -1.0, -0.75, -0.5, -0.25, -0.0, 0.0, 1e-300, 0.25, 0.5, 0.5000001, 1.0, 3.0]
    u = np.concatenate([np.array(np.meshgrid(edges, edges)).reshape(2, -1).T,
                        np.random.default_rng(0).uniform(-1.5, 1.5, (1000, 2))])
    powers = engine_powers(u)
    want = np.array([[main_power(a), side_power(b)] for a, b in u.tolist()]).T
    assert powers.tobytes() == want.tobytes()


# -- bit for bit, alone or in company ------------------------------------------------------------
CASES = [  # (seed, kind of actions)
    (10, "random"), (11, "crash"), (12, "random"), (13, "random"), (14, "crash"), (15, "random"),
]


@pytest.mark.parametrize("kwargs", [{}, {"wind": 1.0, "turbulence": 1.0}, {"crash_on": ("hull",)}],
                         ids=["default", "wind", "legs-may-land"])
def test_each_lander_flies_as_alone_bit_for_bit(kwargs):
    """Six landers, different seeds and actions; two crash within a few dozen steps and
    autoreset (the next episode without a seed, as alone) while the others fly on; the
    rest end later (crash, out of bounds, or land) and autoreset too."""
    n = 400
    Us = [actions(seed, n, kind) for seed, kind in CASES]
    seeds = [seed for seed, _ in CASES]
    together = fly_together(LunarLanderVector(len(CASES), **kwargs), seeds, Us)
    for seed, U, flight in zip(seeds, Us, together):
        assert_same_flights(fly_alone(LunarLander(**kwargs), seed, U), flight)
    ends = [sum(bool(s[2] or s[3]) for s in flight) for flight in together]
    assert min(ends) >= 1 and max(ends) >= 3   # autoresets happened while others flew
    outcomes = {s[4]["outcome"] for flight in together for s in flight}
    assert {"crash", "out_of_bounds"} <= outcomes


def test_a_lander_started_alone_amid_others_flies_as_alone():
    """The fleet's use: autoreset DISABLED, landers reset one at a time (a mask) while the
    others are in flight; each flies as alone."""
    n, seeds = 120, [21, 22, 23]
    Us = [actions(s, n) for s in seeds]
    vec = LunarLanderVector(3, autoreset_mode=AutoresetMode.DISABLED)
    starts = {0: 0, 1: 30, 2: 55}        # lander -> the step before which it starts
    rows = {i: [] for i in starts}
    flying = np.zeros(3, dtype=bool)
    for t in range(n):
        for i, t0 in starts.items():
            if t == t0:
                seed = [None] * 3
                seed[i] = seeds[i]
                mask = np.arange(3) == i
                obs, infos = vec.reset(seed=seed, options={"reset_mask": mask})
                assert infos["_outcome"].tolist() == mask.tolist()
                rows[i].append((obs[i], 0.0, False, False, _info(infos, i)))
                flying[i] = True
        obs, rewards, term, trunc, infos = vec.step(np.stack([U[t - starts[i]] if flying[i]
                                                              else np.zeros(2)
                                                              for i, U in enumerate(Us)]))
        for i in np.flatnonzero(flying):
            if infos["_outcome"][i]:
                rows[i].append((obs[i], rewards[i], term[i], trunc[i], _info(infos, i)))
    for i, seed in enumerate(seeds):
        alone = fly_alone(LunarLander(), seed, Us[i][: n - starts[i]])
        ended = next((t for t, s in enumerate(alone) if s[2] or s[3]), len(alone) - 1)
        assert_same_flights(alone[: ended + 1], rows[i])


def test_a_hard_landing_flies_as_alone():
    """Hulls that hit the ground at 20 m/s and rest on it (crash_on=()): Chipmunk corrects
    their positions, which turns them by more than their rate says (the kernel then takes
    the sine and cosine of the angle afresh)."""
    states = np.array([[10.0, 5.5, 3.0, 0.0, -20.0, 2.0], [9.5, 6.0, 1.6, 3.5, -24.0, -5.0]])
    Us = [np.zeros((100, 2)), actions(3, 100)]
    together = fly_together(LunarLanderVector(2, crash_on=()), [3, 4], Us,
                            options={"state": states})
    for i in range(2):
        alone = fly_alone(LunarLander(crash_on=()), i + 3, Us[i], options={"state": states[i]})
        assert_same_flights(alone, together[i])
    assert np.abs(together[0][-1][0][3:5]).max() < 0.5          # came to rest on the ground


def test_a_start_state_flies_as_alone():
    states = np.array([[10.0, 10.0, 0.1, 0.5, -1.0, 0.2], [5.0, 9.0, -0.2, 0.0, 0.0, 0.0]])
    Us = [actions(s, 60) for s in (1, 2)]
    together = fly_together(LunarLanderVector(2), [1, 2], Us, options={"state": states})
    for i in range(2):
        alone = fly_alone(LunarLander(), i + 1, Us[i], options={"state": states[i]})
        assert_same_flights(alone, together[i])


def test_the_batch_reader_reads_what_the_getters_read():
    """The hulls read back after a step with pymunk's batch iterator (when this pymunk has
    one) or with Chipmunk's four getters: the same flights."""
    if batch_iterators() is None:
        pytest.skip("this pymunk has no batch iterator of bodies")
    seeds, Us = [31, 32, 33], [actions(s, 150) for s in (31, 32, 33)]
    batch = LunarLanderVector(3)
    getters = LunarLanderVector(3)
    getters._spaces = Spaces(getters._physics, batch=False)
    for a, b in zip(fly_together(batch, seeds, Us), fly_together(getters, seeds, Us)):
        assert_same_flights(a, b)


# -- autoreset ----------------------------------------------------------------------------------
def test_next_step_autoreset_ignores_the_action_and_returns_the_start():
    vec = LunarLanderVector(2, max_steps=3)
    vec.reset(seed=[1, 2])
    for _ in range(3):
        _, rewards, term, trunc, infos = vec.step(np.zeros((2, 2)))
    assert trunc.all() and not term.any() and infos["outcome"].tolist() == ["timeout"] * 2
    alone = LunarLander(max_steps=3)
    alone.reset(seed=1)
    for _ in range(3):
        alone.step(np.zeros(2))
    start = alone.reset()[0]
    obs, rewards, term, trunc, infos = vec.step(np.array([[1.0, 1.0], [-1.0, 0.0]]))
    assert obs[0].tobytes() == start.tobytes()
    assert rewards.tolist() == [0.0, 0.0] and not (term.any() or trunc.any())
    assert infos["outcome"].tolist() == [None, None] and infos["_outcome"].all()
    assert infos["engine"].tolist() == [[0.0, 0.0]] * 2


def test_disabled_autoreset_leaves_an_ended_lander_as_it_is():
    vec = LunarLanderVector(2, autoreset_mode="Disabled", max_steps=2)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.DISABLED
    vec.reset(seed=[1, 2])
    vec.step(np.zeros((2, 2)))
    last, _, _, trunc, _ = vec.step(np.zeros((2, 2)))
    assert trunc.all()
    obs, rewards, term, trunc, infos = vec.step(np.ones((2, 2)))
    assert obs.tobytes() == last.tobytes() and rewards.tolist() == [0.0, 0.0]
    assert not (term.any() or trunc.any()) and not infos["_outcome"].any()
    obs, infos = vec.reset(seed=[None, 9], options={"reset_mask": np.array([False, True])})
    assert obs[0].tobytes() == last[0].tobytes()                      # left as it was
    assert obs[1].tobytes() == LunarLander().reset(seed=9)[0].tobytes()
    _, _, _, _, infos = vec.step(np.zeros((2, 2)))
    assert infos["_outcome"].tolist() == [False, True]


def test_a_timeout_truncates_with_its_outcome():
    vec = LunarLanderVector(1, max_steps=4, initial_push=0.0)
    vec.reset(seed=0)
    for _ in range(4):
        _, reward, term, trunc, infos = vec.step(np.array([[0.57, 0.0]]))
    assert trunc[0] and not term[0] and infos["outcome"][0] == "timeout" and reward[0] < 0
    assert reward[0] > -20 * DT


# -- bad input ----------------------------------------------------------------------------------
def _error(f, *args):
    with pytest.raises(ValueError) as exc:
        f(*args)
    return exc


@pytest.mark.parametrize("bad, single, match", [
    (np.zeros(2), np.zeros(3), r"actions must have shape \(2, 2\), got \(2,\)"),
    (np.zeros((2, 3)), np.zeros((2, 1)), r"actions must have shape \(2, 2\), got \(2, 3\)"),
    (np.array([[0.0, 0.0], [np.nan, 0.0]]), np.array([np.nan, 0.0]),
     r"actions must be finite, found nan at index \(1, 0\)"),
    ([[0.0, np.inf], [0.0, 0.0]], [0.0, np.inf], r"actions must be finite, found inf at index"),
    ("go", "go", r"actions must be a numeric array"),
], ids=["1-d", "2x3", "nan", "inf-list", "str"])
def test_bad_actions_raise_what_the_single_env_raises(bad, single, match):
    vec = LunarLanderVector(2)
    vec.reset(seed=0)
    env = LunarLander()
    env.reset(seed=0)
    got = _error(vec.step, bad)
    assert got.match(match)
    assert type(got.value) is type(_error(env.step, single).value)
    assert isinstance(got.value, ArgumentError | DimensionError)


def test_step_before_reset():
    with pytest.raises(ResetNeeded, match="reset"):
        LunarLanderVector(2).step(np.zeros((2, 2)))


@pytest.mark.parametrize("kwargs, match", [
    ({"num_envs": 0}, "num_envs"),
    ({"num_envs": 2.5}, "num_envs"),
    ({"num_envs": 2, "autoreset_mode": AutoresetMode.SAME_STEP}, "autoreset_mode"),
    ({"num_envs": 2, "autoreset_mode": "sometimes"}, "autoreset_mode"),
    ({"num_envs": 2, "render_mode": "human"}, "render_mode"),
    ({"num_envs": 2, "max_steps": 0}, "max_steps"),
])
def test_bad_parameters(kwargs, match):
    with pytest.raises(ArgumentError, match=match):
        LunarLanderVector(**kwargs)


@pytest.mark.parametrize("kwargs, error, match", [
    ({"seed": -1}, ArgumentError, "seed"),
    ({"seed": [1, 2]}, ArgumentError, "a list of 3"),
    ({"seed": [1, -2, 3]}, ArgumentError, r"seed\[1\]"),
    ({"seed": "1"}, ArgumentError, "seed"),
    ({"options": []}, ArgumentError, "options must be a dict"),
    ({"options": {"mask": 1}}, ArgumentError, "reset_mask"),
    ({"options": {"reset_mask": [True, False, True]}}, ArgumentError, "bool ndarray"),
    ({"options": {"reset_mask": np.zeros(3, dtype=bool)}}, ArgumentError, "at least one"),
    ({"options": {"reset_mask": np.ones(2, dtype=bool)}}, ArgumentError, r"\(3,\)"),
    ({"options": {"state": np.zeros(6)}}, DimensionError, r"shape \(3, 6\)"),
])
def test_bad_resets(kwargs, error, match):
    with pytest.raises(error, match=match):
        LunarLanderVector(3).reset(**kwargs)


def test_a_refused_start_names_its_lander():
    states = np.tile([10.0, 10.0, 0.0, 0.0, 0.0, 0.0], (3, 1))
    states[2, 1] = -1.0                                  # below any terrain
    with pytest.raises(ArgumentError, match=r"lander 2: options\['state'\]\[1\] \(y\)"):
        LunarLanderVector(3).reset(seed=0, options={"state": states})


def test_close():
    vec = LunarLanderVector(2)
    vec.reset(seed=0)
    vec.close()
    assert vec.closed
    vec.close()                                          # twice is fine
    with pytest.raises(ClosedEnvironmentError):
        vec.step(np.zeros((2, 2)))
    with pytest.raises(ClosedEnvironmentError):
        vec.reset(seed=0)
