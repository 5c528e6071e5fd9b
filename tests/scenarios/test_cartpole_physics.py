"""The pymunk cart-pole against the analytic one (tests/cartpole_reference.py: Florian's
equations, RK4 at dt/50), its integration order, the pin, the end stops, exact resets.

Measured here (10 substeps, 5 iterations, ``constants.SUBSTEPS``/``ITERATIONS``; largest
|pymunk - analytic| over 1 s from 20 random starts, the acceptance check's inputs
``0.5 sin(0.7 k + trial)``; ``python -m tests.cartpole_reference`` prints the full table):

* near upright (x, x_dot, theta, theta_dot uniform in +-0.5 m, 0.3 m/s, 0.2 rad,
  0.3 rad/s): 1.0e-5 m, 7.5e-5 m/s, 2.4e-4 rad, 8.2e-4 rad/s, 40 times inside the
  acceptance tolerance [0.01, 0.03, 0.01, 0.03]; the tolerance asserted below,
  :data:`TOL_NEAR`, is 3 to 5 times the measured error;
* anywhere a swing-up goes (+-0.5 m, +-2 m/s, any angle, +-5 rad/s; inputs 1.0 sin):
  4.6e-4, 5.3e-4, 7.2e-4, 2.2e-3 (:data:`TOL_WIDE`);
* 20 substeps divide the near-upright error by 4.0 (second order), 2 substeps give 5.8e-3 rad.
"""

import math

import numpy as np
import pytest

from mpc_koopman.core.errors import ArgumentError
from scenarios.cartpole import CartPole
from scenarios.cartpole.constants import DT, FORCE_MAG, POLE_HALF_LENGTH, STOP_X
from scenarios.cartpole.physics import CartPolePhysics
from tests.cartpole_reference import NEAR_UPRIGHT, WIDE, inputs, rk4_step, worst_error

ACCEPTANCE = np.array([0.01, 0.03, 0.01, 0.03])   # m, m/s, rad, rad/s over 1 s
TOL_NEAR = np.array([5e-5, 3e-4, 1e-3, 3e-3])
TOL_WIDE = np.array([2e-3, 2e-3, 3e-3, 1e-2])


def test_matches_florian_near_upright():
    worst = worst_error(CartPolePhysics(), NEAR_UPRIGHT, 0.5)
    assert np.all(worst <= TOL_NEAR), worst
    assert np.all(worst <= ACCEPTANCE / 10), worst


def test_matches_florian_anywhere_a_swing_up_goes():
    worst = worst_error(CartPolePhysics(), WIDE, 1.0, seed=3)
    assert np.all(worst <= TOL_WIDE), worst


def test_error_falls_as_the_square_of_the_substep():
    coarse = worst_error(CartPolePhysics(10), NEAR_UPRIGHT, 0.5, n_starts=8)
    fine = worst_error(CartPolePhysics(20), NEAR_UPRIGHT, 0.5, n_starts=8)
    ratio = coarse / fine
    assert np.all((ratio > 3.0) & (ratio < 5.0)), ratio   # 4 for a second-order method


def test_the_environment_matches_from_its_reset_options():
    """The acceptance check's procedure through the environment: ``reset(options=...)``
    then ``step``, to the tolerance above (episodes end at 12 degrees, as they do)."""
    env = CartPole()
    rng = np.random.default_rng(7)
    worst = np.zeros(4)
    for trial in range(5):
        s = rng.uniform(-NEAR_UPRIGHT, NEAR_UPRIGHT)
        obs, _ = env.reset(seed=trial, options={"state": s})
        np.testing.assert_array_equal(obs, s)
        for u in inputs(trial, 0.5, 50):
            obs, _, terminated, truncated, _ = env.step(np.array([u]))
            s = rk4_step(s, u * FORCE_MAG)
            worst = np.maximum(worst, np.abs(obs - s))
            if terminated or truncated:
                break
    assert np.all(worst <= TOL_NEAR), worst


def test_reset_puts_the_state_exactly_and_the_pin_holds():
    """Over 10 s of swinging, the pin's ends stay within a drift's gap (``l omega^2 h^2``,
    tens of micrometres, closed at the next substep) and the cart on the rail, unturned."""
    physics = CartPolePhysics()
    start = (0.3, 0.0, 2.5, 4.0)
    physics.reset(start)
    assert physics.state == start
    for k in range(500):
        physics.step(0.3 * FORCE_MAG * math.sin(0.5 * k))
        cart = physics.cart.position
        pin = physics.pole.local_to_world((0.0, -POLE_HALF_LENGTH))
        assert abs(pin - cart) < 1e-4 and abs(cart.y) < 1e-6
        assert physics.cart.angle == 0.0 and not physics.at_stop


def test_a_reset_forgets_the_last_episode():
    physics = CartPolePhysics()
    physics.reset((0.0, 0.0, 0.1, 0.0))
    first = [physics.step(3.0) for _ in range(30)]
    physics.reset((1.0, 1.0, -2.0, 5.0))
    for _ in range(40):
        physics.step(-FORCE_MAG)
    physics.reset((0.0, 0.0, 0.1, 0.0))
    assert [physics.step(3.0) for _ in range(30)] == first


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_the_end_stops_hold_the_cart_on_the_rail(side):
    """Driven into a stop at 3 m/s and held against it, the cart stops there (inelastic: it
    goes at most ``v h`` = 6 mm past, and settles back), and it leaves when pushed back."""
    physics = CartPolePhysics()
    physics.reset((side * (STOP_X - 0.2), side * 3.0, 0.0, 0.0))
    xs, hits = [], []
    for _ in range(100):
        xs.append(physics.step(side * FORCE_MAG)[0])
        hits.append(physics.at_stop)
    xs = side * np.array(xs)
    k = hits.index(True)                                   # the step of the impact
    assert 0 < k < 10 and xs[k - 1] < STOP_X
    assert xs.max() < STOP_X + 3.0 * DT / 10 and xs[k + 1] <= xs[k]   # no bounce
    assert xs[-1] == pytest.approx(STOP_X, abs=1e-4)
    for _ in range(20):                                    # the stop lets it go again
        x = side * physics.step(-side * FORCE_MAG)[0]
    assert x < STOP_X - 0.5 and not physics.at_stop


def test_the_end_stops_never_act_inside_an_episode_with_its_bound():
    env = CartPole()
    env.reset(options={"state": [2.0, 3.0, 0.0, 0.0]})
    info = {}
    while not info.get("outcome"):
        _, _, _, _, info = env.step(np.array([1.0]))
        assert not info["at_stop"]
    assert info["outcome"] == "out_of_bounds"


def test_substeps_must_allow_the_half_kick_reading():
    with pytest.raises(ArgumentError, match="substeps == 1`, must be >= 2"):
        CartPolePhysics(substeps=1)
    with pytest.raises(ArgumentError, match="iterations"):
        CartPolePhysics(iterations=0)
    with pytest.raises(ArgumentError, match="substeps must be an integer"):
        CartPolePhysics(substeps=2.5)
    assert CartPolePhysics(2).h == DT / 2
