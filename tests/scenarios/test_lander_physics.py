"""Physical facts of the pymunk lander, and each place where pymunk differs from Box2D."""

import math

import numpy as np
import pytest

from scenarios.lunar_lander import LunarLander
from scenarios.lunar_lander.constants import (
    DT,
    HELIPAD_X1,
    HELIPAD_X2,
    HELIPAD_Y,
    HULL_POLY,
    ITERATIONS,
    LEG_AWAY,
    LEG_DOWN,
    LEG_HALF_H,
    LEG_HALF_W,
    LEG_LIMITS,
    LEG_SIGNS,
    H,
)
from scenarios.lunar_lander.engines import main_power, side_power
from scenarios.lunar_lander.physics import LanderPhysics
from scenarios.lunar_lander.terrain import terrain

HIGH = [10.0, 10.0, 0.0, 0.0, 0.0, 0.0]      # free flight, far above any terrain


def quiet_env(**kwargs):
    return LunarLander(dispersion=0.0, initial_push=0.0, start_noise=0.0, **kwargs)


def fly(env, actions, state=HIGH, seed=0):
    """States (T + 1, 6) under ``actions`` from ``state``."""
    obs, _ = env.reset(seed=seed, options={"state": state})
    out = [obs]
    for a in actions:
        obs, *_ = env.step(np.asarray(a, float))
        out.append(obs)
    return np.array(out)


def shoelace(poly):
    """Area and centroid of a polygon (analytic reference)."""
    p = np.array(poly)
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2
    return area, ((x + xn) * cross).sum() / (6 * area), ((y + yn) * cross).sum() / (6 * area)


# -- mass properties ------------------------------------------------------------------------
def test_hull_mass_and_moment():
    phys = LanderPhysics()
    area, _, cy = shoelace(HULL_POLY)
    assert area == pytest.approx(0.9633, abs=1e-4)
    assert phys.mass == pytest.approx(5.0 * area) == pytest.approx(4.8167, abs=1e-4)
    assert phys.cog == pytest.approx(cy) == pytest.approx(0.1013, abs=1e-4)
    assert phys.moment == pytest.approx(0.7839, abs=1e-4)


def test_leg_mass():
    phys = LanderPhysics()
    for leg in phys.legs:
        assert leg.mass == pytest.approx(4 * LEG_HALF_W * LEG_HALF_H) == pytest.approx(
            0.0711, abs=1e-4)
        assert leg.moment == pytest.approx(leg.mass * ((2 * LEG_HALF_W) ** 2
                                                       + (2 * LEG_HALF_H) ** 2) / 12)


# -- gravity, integration order -------------------------------------------------------------
def system_com_velocity(phys):
    bodies = (phys.hull, *phys.legs)
    momentum = np.sum([b.mass * np.array(b.velocity) for b in bodies], axis=0)
    return momentum / sum(b.mass for b in bodies)


def test_free_fall_gains_minus_0_2_per_step_in_box2d_order():
    """Box2D moves with the updated velocity: y_n = y_0 - 0.2 dt n (n + 1) / 2, v_n = -0.2 n
    (Chipmunk's own order would give n (n - 1) / 2, 4 mm a step higher). The lander as a whole
    falls exactly so; the hull alone carries a few mm/s of its legs settling on their limits
    (Box2D's does too)."""
    env = quiet_env()
    env.reset(seed=0, options={"state": HIGH})
    states, com = [], []
    for _ in range(40):
        states.append(env.step(np.zeros(2))[0])
        com.append(system_com_velocity(env.physics))
    states, com, n = np.array(states), np.array(com), np.arange(1, 41)
    np.testing.assert_allclose(com[:, 1], -0.2 * n, atol=1e-9)
    np.testing.assert_allclose(com[:, 0], 0.0, atol=1e-9)
    np.testing.assert_allclose(states[:, 4], -0.2 * n, atol=5e-3)
    np.testing.assert_allclose(states[:, 1], HIGH[1] - 0.2 * DT * n * (n + 1) / 2, atol=2e-3)
    np.testing.assert_allclose(states[:, 0], HIGH[0], atol=1e-6)
    np.testing.assert_allclose(states[:, [2, 3, 5]], 0.0, atol=1e-4)


def test_full_main_thrust_gains_0_35_less_gravity():
    states = fly(quiet_env(), [(1.0, 0.0)] * 20)
    dv = np.diff(states[:, 4])
    # 13 * 4/30 N s on hull + legs (4.959 kg) = 0.3495 m/s, less gravity's 0.2; the hull
    # alone swings a little against its legs as the thrust sets in
    gain = 13 * 4 / 30 / 4.9589 - 0.2
    assert dv.mean() == pytest.approx(gain, abs=1e-3)
    np.testing.assert_allclose(dv, gain, atol=0.01)


def test_hover_power_about_0_57():
    # powers 1 and 0.5: the thrust is linear in the power
    full, half = (np.diff(fly(quiet_env(), [(u, 0.0)] * 20)[:, 4]).mean() for u in (1.0, 1e-12))
    per_power = (full - half) / 0.5
    hover = 0.2 / per_power
    assert per_power - 0.2 == pytest.approx(full, abs=1e-3)
    assert hover == pytest.approx(0.572, abs=0.005)
    u_hover = 2 * hover - 1
    states = fly(quiet_env(), [(u_hover, 0.0)] * 50)
    assert abs(states[-1, 4]) < 0.02


def test_thrust_is_shared_with_the_legs_in_the_same_step():
    """Engine impulses enter as a force so the solver passes them to the legs at once:
    the hinges stay closed under full thrust (applied to the velocity before the step, they
    opened by 5 cm)."""
    env = quiet_env()
    env.reset(seed=0, options={"state": HIGH})
    phys = env.physics
    worst = 0.0
    for _ in range(30):
        env.step(np.array([1.0, 1.0]))
        for leg, i in zip(phys.legs, LEG_SIGNS, strict=False):
            hinge = leg.local_to_world((i * LEG_AWAY, LEG_DOWN))
            worst = max(worst, abs(hinge - phys.hull.position))
    assert worst < 0.01


# -- engines --------------------------------------------------------------------------------
@pytest.mark.parametrize("u, power", [(-1.0, 0.0), (0.0, 0.0), (1e-9, 0.5), (0.5, 0.75),
                                      (1.0, 1.0), (3.0, 1.0)])
def test_main_power(u, power):
    assert main_power(u) == pytest.approx(power)


@pytest.mark.parametrize("u, power", [(0.0, 0.0), (0.5, 0.0), (-0.5, 0.0), (0.75, 0.75),
                                      (-0.75, -0.75), (1.0, 1.0), (-4.0, -1.0)])
def test_side_power(u, power):
    assert side_power(u) == pytest.approx(power)


@pytest.mark.parametrize("action", [(-1.0, 0.0), (0.0, 0.0), (-0.3, 0.5), (0.0, -0.5),
                                    (-0.7, 0.2)], ids=str)
def test_dead_zones_give_no_thrust(action):
    coast = fly(quiet_env(), [(-1.0, 0.0)] * 20)
    env = LunarLander()                      # with dispersion: it must not matter when off
    np.testing.assert_array_equal(fly(env, [action] * 20), coast)
    assert env.step(np.array(action))[4]["engine"] == (0.0, 0.0)


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_side_engines_turn_as_the_original(direction):
    """u_rot > 0 fires the engine that turns the lander clockwise and pushes it to +x."""
    states = fly(quiet_env(), [(0.0, direction)] * 10)
    assert np.sign(states[-1, 5]) == -direction
    assert np.sign(states[-1, 2]) == -direction
    assert np.sign(states[-1, 3]) == direction


def test_dispersion_scale():
    actions = [(1.0, 1.0)] * 30
    quiet = fly(quiet_env(), actions)
    env = LunarLander(initial_push=0.0, start_noise=0.0)
    a, b = fly(env, actions, seed=1), fly(env, actions, seed=2)
    assert not np.array_equal(a, quiet) and not np.array_equal(a, b)
    np.testing.assert_allclose(a, quiet, atol=0.5)    # a perturbation, not another engine


# -- legs: motor sign, joint angles, start pose ---------------------------------------------
def test_legs_start_hinged_and_rest_at_the_limit():
    env = quiet_env()
    env.reset(seed=0, options={"state": HIGH})
    phys = env.physics
    for leg, i in zip(phys.legs, LEG_SIGNS, strict=False):     # hinged at the start (Box2D: apart)
        hinge = leg.local_to_world((i * LEG_AWAY, LEG_DOWN))
        assert abs(hinge - phys.hull.position) < 1e-12
    for _ in range(50):
        env.step(np.zeros(2))
    rel = [leg.angle - phys.hull.angle for leg in phys.legs]
    # Box2D's limits count from the creation pose (leg at 0.05 i): rest at -0.35 i
    np.testing.assert_allclose(rel, [0.35, -0.35], atol=0.01)
    assert phys.legs[0].position.x > phys.hull.position.x    # legs[0] hangs on the +x side


def set_leg_angles(phys, rel):
    """Swing the legs, hinged, to angles ``rel`` relative to the hull."""
    hull = phys.hull
    for leg, i, r in zip(phys.legs, LEG_SIGNS, rel, strict=False):
        leg.angle = hull.angle + r
        leg.position = (0, 0)
        leg.position = hull.position - leg.local_to_world((i * LEG_AWAY, LEG_DOWN))
        leg.velocity = hull.velocity
        leg.angular_velocity = hull.angular_velocity


def test_motor_sign_drives_legs_as_box2d():
    """Box2D's motor speed of leg i is +0.3 i; pymunk's SimpleMotor takes the negated rate."""
    phys = LanderPhysics()
    xs, ys = terrain(np.random.default_rng(0))
    phys.reset(xs, ys, HIGH)
    mid = [sum(lim) / 2 for lim in LEG_LIMITS]
    set_leg_angles(phys, mid)
    for _ in range(10):
        phys.step(0.0, 0.0)
        rate = [leg.angular_velocity - phys.hull.angular_velocity for leg in phys.legs]
        np.testing.assert_allclose(rate, [0.3 * i for i in LEG_SIGNS], atol=1e-3)


def test_limits_hold_the_legs():
    phys = LanderPhysics()
    xs, ys = terrain(np.random.default_rng(0))
    phys.reset(xs, ys, HIGH)
    set_leg_angles(phys, [1.2, -1.2])           # beyond the upper limits
    for _ in range(100):
        phys.step(0.0, 0.0)
    for leg, (lo, hi) in zip(phys.legs, LEG_LIMITS, strict=False):
        assert lo - 0.01 <= leg.angle - phys.hull.angle <= hi + 0.01


# -- reuse across episodes, sleeping, iterations --------------------------------------------
def test_reset_forgets_the_last_episode():
    """Chipmunk warm-starts constraints; a reset makes new ones, so a used env flies as a new
    one does."""
    used = quiet_env()
    fly(used, [(1.0, 1.0)] * 40 + [(1.0, -1.0)] * 30)  # to just before it leaves the world
    actions = [(1.0, 0.0)] * 20 + [(0.5, 1.0)] * 20
    np.testing.assert_array_equal(fly(used, actions), fly(quiet_env(), actions))


def test_no_sleeping_a_landed_lander_keeps_flying():
    """Box2D's sleep ended the original's episodes; here only the task's rules do."""
    env = quiet_env(crash_on=())
    env.reset(seed=0, options={"state": [10.0, 3.3 + 1.2, 0, 0, 0, 0]})
    assert math.isinf(env.physics.space.sleep_time_threshold)
    touched = False
    for _ in range(300):
        _, _, terminated, truncated, info = env.step(np.zeros(2))
        assert not terminated and not truncated
        touched |= info["legs"] == (True, True)
    assert touched and not env.physics.hull.is_sleeping


def test_iterations_enough():
    """ITERATIONS solver iterations fly as 60 would (Box2D ran 180 / 60); 10 would not hold
    the legs to their hinges (see test_thrust_is_shared_with_the_legs_in_the_same_step)."""
    actions = [(1.0, 1.0)] * 20 + [(0.6, -1.0)] * 20 + [(0.7, 0.75)] * 20
    few = fly(quiet_env(iterations=ITERATIONS), actions)
    many = fly(quiet_env(iterations=60), actions)
    np.testing.assert_allclose(few, many, atol=0.02)


# -- terrain --------------------------------------------------------------------------------
def test_terrain_pad_and_range():
    for seed in range(5):
        xs, ys = terrain(np.random.default_rng(seed))
        np.testing.assert_allclose(xs, np.arange(11) * 2.0)
        pad = (xs >= HELIPAD_X1) & (xs <= HELIPAD_X2)
        np.testing.assert_allclose(ys[pad], 0.99 * HELIPAD_Y)
        assert np.all((ys >= 0) & (ys <= 0.99 * H / 2))


# -- against the original -------------------------------------------------------------------
class _ZeroRNG:
    """Stands in for the original's generator: no push, flat-free terrain, no dispersion."""

    def uniform(self, low=0.0, high=1.0, size=None):
        return 0.0 if size is None else np.zeros(size)

    def integers(self, *args, **kwargs):
        return 0


def test_cross_check_with_box2d():
    pytest.importorskip("Box2D")
    import gymnasium as gym

    ref_env = gym.make("LunarLanderContinuous-v3").unwrapped
    ref_env.reset(seed=0)
    ref_env._np_random = _ZeroRNG()
    ref_env.reset()                     # the original takes one zero step inside reset
    lander = ref_env.lander

    def ref():
        return np.array([*lander.position, lander.angle, *lander.linearVelocity,
                         lander.angularVelocity])

    env = quiet_env()
    env.reset(seed=0)
    ours = [env.step(np.zeros(2))[0]]
    theirs = [ref()]
    seq = [(1.0, 0.0)] * 15 + [(0.6, 1.0)] * 8 + [(0.6, -1.0)] * 8 + [(0.0, 0.0)] * 10 \
        + [(0.7, 0.75)] * 19
    assert len(seq) == 60
    for a in seq:
        ref_env.step(np.array(a))
        ours.append(env.step(np.array(a))[0])
        theirs.append(ref())
    err = np.abs(np.array(ours) - np.array(theirs)).max(axis=0)
    assert np.all(err[[0, 1]] < 0.05), err
    assert err[2] < 0.02, err
    assert np.all(err[[3, 4, 5]] < 0.05), err
    assert np.abs(np.array(theirs)[:, 2]).max() > 0.3     # the sequence does turn the lander
