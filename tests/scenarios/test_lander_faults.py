"""Bad input refused where it enters the lander: its constructor's arguments, start states,
actions and steps after the end (real pymunk physics, no mocks). Counted in the closing table.
"""

import math
import pickle
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from hypothesis import HealthCheck, assume, event, example, given, settings
from hypothesis import strategies as st

from mpc_koopman.core.errors import ArgumentError, DimensionError
from scenarios.lunar_lander import ENV_ID, EpisodeEnded, LunarLander
from scenarios.lunar_lander.constants import (
    MAX_EPISODE_STEPS,
    MAX_ITERATIONS,
    MAX_SCALE,
    MAX_START_RATE,
    MAX_START_SPEED,
    START_Y_MAX,
    H,
    W,
)
from scenarios.lunar_lander.physics import LanderPhysics
from tests import tally

SUITE = "scenarios: the lander's arguments, starts and steps"

NAMES = ("x", "y", "theta", "vx", "vy", "omega")


# -- the lander's constructor ------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"iterations": 10**9}, r"`iterations == 1000000000`, must be <= 1000"),
        ({"iterations": MAX_ITERATIONS + 1}, "iterations"),
        ({"iterations": 0}, "iterations"),
        ({"iterations": 2.5}, "iterations must be an integer"),
        ({"iterations": True}, "iterations must be an integer"),
        ({"iterations": "30"}, "iterations must be an integer"),
        ({"max_steps": 10**9}, r"`max_steps == 1000000000`, must be <= 100000"),
        ({"max_steps": -1}, "max_steps"),
        ({"max_steps": None}, "max_steps must be an integer"),
        ({"dispersion": MAX_SCALE + 0.1}, r"dispersion .*must be <= 5"),
        ({"dispersion": float("inf")}, "dispersion .*finite"),
        ({"initial_push": 1e300}, "initial_push"),
        ({"initial_push": -0.5}, "initial_push"),
        ({"start_noise": float("nan")}, "start_noise"),
        ({"start_noise": "1"}, "start_noise"),
        ({"wind": 1e9}, "wind"),
        ({"turbulence": -0.1}, "turbulence"),
        ({"turbulence": None}, "turbulence must be a real number"),
        ({"goal": (30.0, 5.0)}, "goal .*inside the screen"),
        ({"goal": (10.0, -1.0)}, "goal"),
        ({"goal": (10.0, H + 1)}, "goal"),
        ({"goal": (float("nan"), 5.0)}, "goal must be finite"),
        ({"goal": "ab"}, "goal must be a numeric array"),
        ({"goal": None}, "goal must have shape"),
        ({"goal": (1.0, 2.0, 3.0)}, r"goal must have shape \(2,\)"),
        ({"goal_radius": 0.0}, "goal_radius"),
        ({"goal_radius": W + 1}, "goal_radius .*<= 20"),
        ({"goal_radius": 1e300}, "goal_radius"),
        ({"goal_radius": float("nan")}, "goal_radius"),
        ({"success_dist": 0.0}, "success_dist"),
        ({"success_vx": -1.0}, "success_vx"),
        ({"success_vy": float("inf")}, "success_vy"),
        ({"success_omega": "x"}, "success_omega"),
        ({"crash_on": 5}, "crash_on must be a tuple"),
        ({"crash_on": "hull"}, "crash_on"),
        ({"crash_on": ("feet",)}, "crash_on"),
        ({"crash_on": None}, "crash_on"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"render_mode": 5}, "render_mode"),
    ],
)
def test_bad_constructor_arguments(kwargs, match):
    with pytest.raises((ArgumentError, DimensionError), match=match):
        LunarLander(**kwargs)
    tally.add(SUITE, refused=1)


def test_the_limits_themselves_are_accepted_and_a_step_stays_cheap():
    env = LunarLander(
        iterations=MAX_ITERATIONS,
        max_steps=MAX_EPISODE_STEPS,
        dispersion=MAX_SCALE,
        initial_push=MAX_SCALE,
        start_noise=MAX_SCALE,
        wind=MAX_SCALE,
        turbulence=MAX_SCALE,
        goal_radius=W,
    )
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(20):
        obs, *_ = env.step(np.array([1.0, 1.0]))
    assert time.perf_counter() - start < 2.0  # 10**9 iterations took > 30 s for one step
    assert np.isfinite(obs).all()


@pytest.mark.parametrize("seed", range(40))
def test_the_drawn_start_lies_in_the_box_a_given_start_must(seed):
    """At the largest scales the drawn start is itself an accepted start state."""
    wild = LunarLander(initial_push=MAX_SCALE, start_noise=MAX_SCALE)
    obs, _ = wild.reset(seed=seed)
    again, _ = LunarLander().reset(seed=seed, options={"state": obs})
    np.testing.assert_array_equal(again, obs)


# -- start states ------------------------------------------------------------------------------
SPECIALS = (math.nan, math.inf, -math.inf, 1e300, -1e300)
#: Per entry of the state: the accepted range, and a wider one around it.
RANGES = (
    ((0.0, W), (-5.0, W + 5)),
    ((-3.0, START_Y_MAX), (-3.0, START_Y_MAX + 10)),
    ((-math.pi, math.pi), (-10.0, 10.0)),
    ((-MAX_START_SPEED, MAX_START_SPEED), (-40, 40)),
    ((-MAX_START_SPEED, MAX_START_SPEED), (-40, 40)),
    ((-MAX_START_RATE, MAX_START_RATE), (-40, 40)),
)


@st.composite
def states(draw):
    """[x, y, theta, vx, vy, omega]: mostly in the world, y often just above the terrain
    where the ground test decides; now and then an entry outside, not finite or huge."""
    out = []
    for i, (inside, around) in enumerate(RANGES):
        pick = draw(st.integers(0, 29))
        if pick == 0:
            out.append(draw(st.sampled_from(SPECIALS)))
        elif pick <= 2:
            out.append(draw(st.floats(*around)))
        elif i == 1 and pick <= 18:
            out.append(draw(st.floats(2.0, 8.0)))
        else:
            out.append(draw(st.floats(*inside)))
    return out


def _terrain(seed):
    env = LunarLander()
    env.reset(seed=seed)  # the terrain is the seed's first draw, options or not
    return env.terrain


def _ground_oracle(state, xs, ys):
    """(hull clearance, least leg-corner clearances) of pymunk's own shapes placed at the
    state's pose; the hull's by dense sampling of its edges (independent of the env's exact
    geometry), m."""
    phys = LanderPhysics()
    phys.reset(xs, ys, (state[0], state[1], state[2], 0.0, 0.0, 0.0))
    polys = [np.array([s.body.local_to_world(v) for v in s.get_vertices()]) for s in phys._shapes]
    hull, legs = polys[0], polys[1:]
    t = np.linspace(0.0, 1.0, 2000)[:, None, None]
    edges = hull[None] + t * (np.roll(hull, -1, axis=0)[None] - hull[None])
    pts = edges.reshape(-1, 2)
    hull_clear = float(np.min(pts[:, 1] - np.interp(pts[:, 0], xs, ys)))
    leg_clear = [leg[:, 1] - np.interp(leg[:, 0], xs, ys) for leg in legs]
    return hull_clear, leg_clear


def _expected_refusal(state, seed):
    """(what, regex): what the start must give, and the regex a refusal must match."""
    if not all(math.isfinite(v) for v in state):
        return "not finite", r"options\['state'\] must be finite"
    x, y, th, vx, vy, w = state
    checks = (
        0 < x < W,
        y <= START_Y_MAX,
        abs(th) <= math.pi,
        abs(vx) <= MAX_START_SPEED,
        abs(vy) <= MAX_START_SPEED,
        abs(w) <= MAX_START_RATE,
    )
    for i, ok in enumerate(checks):
        if not ok:
            return f"outside: {NAMES[i]}", rf"options\['state'\]\[{i}\] \({NAMES[i]}\) == "
    hull, legs = _ground_oracle(state, *_terrain(seed))
    assume(abs(hull) > 0.01)  # sampling resolution
    assume(all(np.abs(c).min() > 1e-6 for c in legs))
    if hull < 0:
        return "hull below", r"options\['state'\]\[1\] \(y\) == .*the hull would start .* below"
    if any((c < 0).all() for c in legs):
        return "leg buried", r"options\['state'\]\[1\] \(y\) == .*leg \d would start buried"
    return ("accepted, legs in contact" if any((c < 0).any() for c in legs) else "accepted", None)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(state=states(), seed=st.integers(0, 2**31 - 1))
@example(state=[10.0, 3.64, 0.0, 0.0, 0.0, 0.0], seed=0)  # legs pressed into the pad
@example(state=[10.0, 3.92, 1.57, 0.0, 0.0, 0.0], seed=0)  # on its side, a leg buried
@example(state=[10.0, 3.62, 0.0, 0.0, 0.0, 0.0], seed=0)  # the hull 1.3 cm in the pad
def test_start_states_property(state, seed):
    """Finite and in the world and above the ground: accepted, started exactly there, and the
    flight stays finite. Anything else: one ArgumentError naming the entry, and no episode."""
    what, want = _expected_refusal(state, seed)
    event(what)
    env = LunarLander()
    if want is None:
        obs, _ = env.reset(seed=seed, options={"state": state})
        np.testing.assert_array_equal(obs, state)
        for _ in range(5):
            obs, reward, terminated, truncated, _ = env.step(np.array([1.0, -1.0]))
            assert np.isfinite(obs).all() and math.isfinite(reward)
            if terminated or truncated:
                break
        tally.add(SUITE, accepted=1)
    else:
        with pytest.raises(ArgumentError, match=want) as err:
            env.reset(seed=seed, options={"state": state})
        assert "\n" not in str(err.value)
        with pytest.raises(ResetNeeded, match=r"call reset\(\) before step\(\)"):
            env.step(np.zeros(2))
        tally.add(SUITE, refused=1)


@pytest.mark.parametrize(
    "state, match",
    [
        ([10.0, -3.0, 0, 0, 0, 0], "the hull would start 6.63 m below the ground"),  # seed 0
        ([10.0, 3.2, 0, 0, 0, 0], "the hull would start 0.433 m below the ground"),
        ([10.0, 1e300, 0, 0, 0, 0], r"\[1\] \(y\) == 1e\+300, must be <= 26.67"),
        ([1e300, 5.0, 0, 0, 0, 0], r"\[0\] \(x\) == 1e\+300, must be in \(0, 20\)"),
        ([0.0, 8.0, 0, 0, 0, 0], r"\[0\] \(x\) == 0.0, must be in \(0, 20\)"),
        ([10.0, 8.0, 0, 1e300, 0, 0], r"\[3\] \(vx\) == 1e\+300, must be in \[-25, 25\]"),
        ([10.0, 8.0, 7.0, 0, 0, 0], r"\[2\] \(theta\) == 7.0"),
        ([10.0, 8.0, 0, 0, 0, -21.0], r"\[5\] \(omega\) == -21.0"),
        ([10.0, 8.0, 0, 0, float("nan"), 0], r"must be finite, found nan at index \(4,\)"),
        ([1.0] * 5, r"options\['state'\] must have shape \(6,\), got \(5,\)"),
        ([[1.0] * 6], r"must have shape \(6,\), got \(1, 6\)"),
        (5.0, r"must have shape \(6,\), got \(\)"),
        ("abcdef", "options\\['state'\\] must be a numeric array"),
        ([[1.0], [1.0, 2.0]], "options\\['state'\\] must be a numeric array"),
    ],
)
def test_start_state_examples(state, match):
    with pytest.raises((ArgumentError, DimensionError), match=match):
        LunarLander().reset(seed=0, options={"state": state})


def test_touching_legs_start_in_contact_and_a_buried_leg_is_refused():
    # The pad of seed 0 is at y = 3.3 from x = 8 to 12; the hull's bottom is 0.333 m below its
    # origin and the feet reach 0.61 m below it.
    env = LunarLander(crash_on=("hull",))
    env.reset(seed=0, options={"state": [10.0, 3.3 + 0.34, 0.0, 0.0, 0.0, 0.0]})
    *_, info = env.step(np.zeros(2))
    assert all(info["legs"]) and info["outcome"] is None  # feet pressed into the pad: contact
    # On its side (1.57 rad) 5 cm above the pad, leg 1 lies wholly in it: no contact to see.
    with pytest.raises(ArgumentError, match="leg 1 would start buried in the ground"):
        env.reset(seed=0, options={"state": [10.0, 3.92, 1.57, 0.0, 0.0, 0.0]})


@pytest.mark.parametrize(
    "seed, options, match",
    [
        (-1, None, "`seed == -1`, must be >= 0"),
        (1.5, None, "seed must be an integer"),
        ("x", None, "seed must be an integer"),
        (True, None, "seed must be an integer"),
        (0, "state", "options must be a dict or None, got str"),
        (0, [1.0] * 6, "options must be a dict or None, got list"),
        (0, {"start": [1.0] * 6}, "options may hold 'state' only"),
    ],
)
def test_bad_reset_arguments(seed, options, match):
    with pytest.raises(ArgumentError, match=match):
        LunarLander().reset(seed=seed, options=options)
    tally.add(SUITE, refused=1)


def test_a_numpy_integer_seed_is_a_seed():
    a, _ = LunarLander().reset(seed=np.int64(7))
    b, _ = LunarLander().reset(seed=7)
    np.testing.assert_array_equal(a, b)


# -- actions -----------------------------------------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(
    action=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=2, max_size=2),
    as_list=st.booleans(),
)
def test_actions_property(action, as_list):
    """Any finite action is clipped and flies finitely; a non-finite one is refused."""
    env = LunarLander()
    env.reset(seed=3)
    a = action if as_list else np.array(action)
    if all(math.isfinite(v) for v in action):
        obs, reward, *_, info = env.step(a)
        assert np.isfinite(obs).all() and math.isfinite(reward)
        main, side = info["engine"]
        assert main == 0.0 or 0.5 <= main <= 1.0
        assert side == 0.0 or 0.5 <= abs(side) <= 1.0
        tally.add(SUITE, accepted=1)
    else:
        with pytest.raises(ArgumentError, match="action must be finite"):
            env.step(a)
        tally.add(SUITE, refused=1)


@pytest.mark.parametrize(
    "action",
    [np.zeros(3), np.zeros((1, 2)), [], None, {"a": 1}],
    ids=["3", "1x2", "empty", "None", "dict"],
)
def test_mis_shaped_actions(action):
    env = LunarLander()
    env.reset(seed=3)
    with pytest.raises((ArgumentError, DimensionError), match="action must"):
        env.step(action)
    tally.add(SUITE, refused=1)


# -- after the end -----------------------------------------------------------------------------
def run_to_end(env, state, action=(0.0, 0.0)):
    env.reset(seed=0, options={"state": state})
    for _ in range(2000):
        *_, terminated, truncated, info = env.step(np.array(action))
        if terminated or truncated:
            return info["outcome"]
    raise AssertionError("the episode did not end")


@pytest.mark.parametrize(
    "make, state, outcome",
    [
        (LunarLander, [10.0, 6.0, 0.0, 0.0, 0.0, 0.0], "success"),
        (LunarLander, [10.0, 5.0, 0.0, 0.0, -3.0, 0.0], "crash"),
        (LunarLander, [0.3, 10.0, 0.0, -5.0, 0.0, 0.0], "out_of_bounds"),
        (lambda: LunarLander(max_steps=3), [10.0, 10.0, 0.0, 0.0, 0.0, 0.0], "timeout"),
        (lambda: gym.make(ENV_ID), [10.0, 5.0, 0.0, 0.0, -3.0, 0.0], "crash"),
    ],
    ids=["success", "crash", "out_of_bounds", "timeout", "gymnasium.make"],
)
def test_a_step_after_the_end_is_refused(make, state, outcome):
    env = make()
    assert run_to_end(env, state) == outcome
    for _ in range(2):  # and stays refused
        with pytest.raises(
            EpisodeEnded,
            match=rf"the episode ended \({outcome}\) after \d+ "
            r"steps; call reset\(\) before step\(\)",
        ) as err:
            env.step(np.zeros(2))
        assert isinstance(err.value, ResetNeeded) and isinstance(err.value, RuntimeError)
    copy = pickle.loads(pickle.dumps(env))
    with pytest.raises(EpisodeEnded):
        copy.step(np.zeros(2))
    env.reset(seed=1)
    assert np.isfinite(env.step(np.zeros(2))[0]).all()


def test_a_refused_reset_leaves_no_episode():
    env = LunarLander()
    env.reset(seed=0)
    env.step(np.zeros(2))
    with pytest.raises(ArgumentError):
        env.reset(seed=0, options={"state": [10.0, -1.0, 0, 0, 0, 0]})
    with pytest.raises(ResetNeeded, match=r"call reset\(\) before step\(\)") as err:
        env.step(np.zeros(2))
    assert not isinstance(err.value, EpisodeEnded)


def test_a_used_env_reset_after_its_end_flies_as_a_new_one():
    """The end's refusal does not change what a reset after it gives (the fleet resets an
    ended environment for the next trial)."""

    def flight(env):
        env.reset(seed=4, options={"state": [10.0, 10.0, 0.0, 0.0, 0.0, 0.0]})
        return np.array([env.step(np.array([1.0, 0.5]))[0] for _ in range(30)])

    used = LunarLander()
    run_to_end(used, [0.3, 10.0, 0.0, -5.0, 0.0, 0.0])
    with pytest.raises(EpisodeEnded):
        used.step(np.zeros(2))
    np.testing.assert_array_equal(flight(used), flight(LunarLander()))


