"""A complex action (or array) is refused by name, not cast to its real part with only a
numpy ComplexWarning (issue 23): the lander's step, the cart-pole's, and core's as_array that
every array entering the toolkit goes through."""

import warnings

import numpy as np
import pytest

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import as_array
from mpc_koopman.models.linear import LinearModel
from scenarios.lunar_lander.env import LunarLander

COMPLEX = [
    np.array([1 + 0j, 0]),  # imaginary part zero: still refused (the type is wrong)
    np.array([0.5 + 1j, 0]),
    np.array([1, 0], dtype=np.complex64),
    np.array([[0.2 + 0j, 0.1]])[0],  # a view
    np.array([0.5, 0.2, 9.0], dtype=complex)[:2],
]


def _env(make):
    env = make()
    env.reset(seed=0)
    return env


@pytest.mark.parametrize("action", COMPLEX, ids=range(len(COMPLEX)))
def test_the_lander_refuses_a_complex_action(action):
    env = _env(LunarLander)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ComplexWarning either
        with pytest.raises(ArgumentError, match=r"^action must be real, got complex values"):
            env.step(action)
    env.step(np.array([0.5, 0.2]))  # the episode goes on
    env.step(np.array([1, 0]))  # an integer action is still read as floats


@pytest.mark.parametrize("action", COMPLEX[:3], ids=range(3))
def test_the_cartpole_refuses_a_complex_action(action):
    from scenarios.cartpole.env import CartPole

    env = _env(CartPole)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ArgumentError, match="must be real, got complex values"):
            env.step(action[:1])


@pytest.mark.parametrize("value", [np.complex128(1.0), np.eye(2, dtype=complex)])
def test_as_array_and_what_uses_it_refuse_complex_values(value):
    with pytest.raises(ArgumentError, match=r"^A must be real, got complex values"):
        as_array(value, "A")
    with pytest.raises(ArgumentError, match=r"^A must be real"):
        LinearModel(np.eye(2, dtype=complex), np.ones((2, 1)))
