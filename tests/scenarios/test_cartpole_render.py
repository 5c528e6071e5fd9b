"""Drawing the cart-pole (``SDL_VIDEODRIVER=dummy``, set by conftest): frames as arrays, the
scene where the state says, drawing on a given surface, the human window."""

import math

import numpy as np
import pygame
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import data_equivalence

from scenarios.cartpole import CartPole
from scenarios.cartpole.render import CART, POLE, RAIL_Y_PX, draw, to_pixels


def frame(state, **kw):
    env = CartPole(render_mode="rgb_array", **kw)
    env.reset(options={"state": state})
    return env, env.render()


def where(img, colour):
    """Rows and columns of the pixels of ``colour``."""
    return np.nonzero(np.all(img == colour, axis=-1))


def test_a_frame_is_an_rgb_array():
    _, img = frame([0.0, 0.0, 0.0, 0.0])
    assert img.shape == (400, 600, 3) and img.dtype == np.uint8
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 4


@pytest.mark.parametrize("x", [-1.5, 0.0, 2.0])
def test_the_cart_and_pole_are_where_the_state_says(x):
    _, img = frame([x, 0.0, 0.0, 0.0], x_limit=None)
    rows, cols = where(img, CART)
    assert abs(cols.mean() - to_pixels(x, 0.0)[0]) < 1.5
    rows, cols = where(img, POLE)
    assert rows.max() <= RAIL_Y_PX and rows.min() < RAIL_Y_PX - 90   # 1 m up, 100 px/m
    _, img = frame([x, 0.0, math.pi, 0.0], x_limit=None, task="swing-up")
    rows, _ = where(img, POLE)
    assert rows.min() >= RAIL_Y_PX - 5 and rows.max() > RAIL_Y_PX + 90      # hanging
    _, img = frame([x, 0.0, 0.5, 0.0], x_limit=None)                 # leaning toward +x
    rows, cols = where(img, POLE)
    assert cols[rows.argmin()] > to_pixels(x, 0.0)[0] + 40


def test_draw_paints_any_surface_like_render():
    env, img = frame([0.3, 0.0, -0.1, 0.0])
    surface = pygame.Surface((800, 500))
    surface.fill((1, 2, 3))
    draw(surface, env)
    big = np.transpose(pygame.surfarray.array3d(surface), (1, 0, 2))
    np.testing.assert_array_equal(big[:400, :600], img)
    assert np.all(big[400:, :] == (1, 2, 3)) and np.all(big[:, 600:] == (1, 2, 3))


def test_render_needs_a_mode_and_a_reset():
    with pytest.raises(ResetNeeded):
        CartPole(render_mode="rgb_array").render()
    env = CartPole()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_rendering_does_not_change_the_trajectory():
    def run(env):
        out = [env.reset(seed=4)]
        for _ in range(60):
            out.append(env.step(0.5 * np.sign(out[-1][0][2:3])))   # lean-chasing: upright
            if env.render_mode:
                env.render()
        return out

    assert data_equivalence(run(CartPole()), run(CartPole(render_mode="rgb_array")), exact=True)


def test_the_human_window_opens_and_closes():
    env = CartPole(render_mode="human")
    env.reset(seed=0)                                   # a reset draws the first frame
    window = env._renderer.window
    assert window is not None and window.get_size() == (600, 400)
    env.step(np.array([0.5]))
    env.close()
    assert env._renderer is None
