"""Rendering the lander headless: the frame shows the goal circle and the lander where they are,
through the renderer hook that draws onto any surface at any scale."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np  # noqa: E402
import pygame  # noqa: E402
import pytest  # noqa: E402
from gymnasium.error import ResetNeeded  # noqa: E402

from scenarios.lunar_lander import LunarLander  # noqa: E402
from scenarios.lunar_lander.constants import SCALE  # noqa: E402
from scenarios.lunar_lander.render import (  # noqa: E402
    GOAL_COLOUR,
    GROUND,
    HULL_FILL,
    SKY,
    to_pixels,
)

STATE = [5.0, 9.0, 0.0, 0.0, 0.0, 0.0]


def frame(**kwargs):
    env = LunarLander(render_mode="rgb_array", **kwargs)
    env.reset(seed=0, options={"state": STATE})
    return env, env.render()


def pixel(img, x, y):
    col, row = to_pixels(x, y)
    return tuple(int(c) for c in img[int(round(row)), int(round(col))])


def test_rgb_array_shape():
    _, img = frame()
    assert img.shape == (400, 600, 3) and img.dtype == np.uint8


@pytest.mark.parametrize("goal, radius", [((10.0, 6.0), 1.0), ((14.0, 9.0), 1.5)])
def test_goal_circle_at_the_goal(goal, radius):
    _, img = frame(goal=goal, goal_radius=radius)
    gx, gy = goal
    for dx, dy in [(radius, 0.0), (-radius, 0.0), (0.0, radius), (0.0, -radius)]:
        col, row = to_pixels(gx + dx, gy + dy)
        patch = img[int(row) - 2:int(row) + 3, int(col) - 2:int(col) + 3].reshape(-1, 3)
        assert any(tuple(p) == GOAL_COLOUR for p in patch)
    assert pixel(img, gx, gy) == SKY                       # a ring, not a disc


def test_lander_and_terrain_drawn_where_they_are():
    _, img = frame()
    assert pixel(img, STATE[0], STATE[1] + 0.1) == HULL_FILL
    assert pixel(img, STATE[0] + 2.0, STATE[1]) == SKY
    assert pixel(img, 10.0, 0.5) == GROUND                  # below the pad


def test_flames_appear_and_rendering_changes_nothing():
    env, _ = frame()
    plain = LunarLander()
    plain.reset(seed=0, options={"state": STATE})
    for _ in range(10):
        a = np.array([1.0, 1.0])
        np.testing.assert_array_equal(env.step(a)[0], plain.step(a)[0])
    assert env._renderer.particles
    img = env.render()
    flame = {(255, int(255 * h * 0.8), int(255 * h * 0.3)) for h in np.linspace(0.2, 1, 81)}
    colours = {tuple(int(c) for c in p) for p in img.reshape(-1, 3)}
    assert not colours.isdisjoint(flame)


def test_human_mode_headless():
    env = LunarLander(render_mode="human")
    env.reset(seed=0)
    assert env.step(np.array([1.0, 0.0]))[0].shape == (6,)
    assert env.render() is None
    env.close()


def test_no_render_mode_warns():
    env = LunarLander()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


# -- the renderer hook: draw(surface, scale) onto any surface --------------------------------
def test_draw_onto_a_surface_at_scale_2():
    env, _ = frame()
    surf = pygame.Surface(env.renderer.size(2.0))
    assert surf.get_size() == (1200, 800)
    env.renderer.draw(surf, 2.0)
    col, row = to_pixels(STATE[0], STATE[1] + 0.1, 2.0)
    assert tuple(surf.get_at((int(col), int(row))))[:3] == HULL_FILL
    gx, gy = to_pixels(*env.goal, 2.0)
    r = env.goal_radius * SCALE * 2.0
    assert tuple(surf.get_at((int(gx + r - 2), int(gy))))[:3] == GOAL_COLOUR
    assert tuple(surf.get_at((int(gx), int(gy))))[:3] == SKY


def test_fixed_parts_are_drawn_once_per_episode_and_scale():
    env, _ = frame()
    r = env.renderer
    surf = pygame.Surface(r.size(1.0))
    r.draw(surf)
    layer = r._static[1]
    env.step(np.array([1.0, 0.0]))
    r.draw(surf)
    assert r._static[1] is layer  # blitted again, not redrawn
    r.draw(pygame.Surface(r.size(2.0)), 2.0)
    assert r._static[1] is not layer and r._static[1].get_size() == (1200, 800)
    env.reset(seed=1)  # a new terrain
    r.draw(surf)
    assert r._static[1].get_size() == (600, 400)
    np.testing.assert_array_equal(  # the new terrain is drawn, not the old one
        pygame.surfarray.array3d(surf).swapaxes(0, 1), env.render())


def test_the_hook_needs_a_render_mode_and_a_reset():
    assert LunarLander().renderer is None
    env = LunarLander(render_mode="rgb_array")
    with pytest.raises(ResetNeeded, match="reset"):
        env.renderer.draw(pygame.Surface((600, 400)))
