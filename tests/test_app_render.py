"""The participant program draws the scene where the state says, and the inputs panel."""

import numpy as np
import pygame
import pytest

from mpc_koopman.app.inputs import InputConfig, UserInput
from mpc_koopman.app.loop import App
from mpc_koopman.app.overlay import BLOCKED, OPTIMAL, PANEL_H, PASSED
from scenarios.lunar_lander import make_task
from scenarios.lunar_lander.constants import SCALE
from scenarios.lunar_lander.render import GOAL_COLOUR, HULL_FILL, SKY, to_pixels

TASK = make_task()


@pytest.fixture
def app():
    pygame.init()
    env = TASK.make_env(render_mode="rgb_array")
    a = App(env, UserInput(InputConfig.load(None, 2), 50.0), TASK.input_names, pace=None)
    yield a
    a.close()


def pixel(img, x, y):
    return tuple(img.get_at((int(round(x)), int(round(y)))))[:3]


def test_frame_png_shows_goal_and_lander(app, tmp_path):
    state = [4.0, 9.0, 0.0, 0.0, 0.0, 0.0]
    app.env.reset(seed=2, options={"state": state})
    app.draw_scene()
    app.show()
    app.screenshot(tmp_path / "frame.png")
    img = pygame.image.load(str(tmp_path / "frame.png"))
    assert img.get_size() == (600, 400 + PANEL_H)
    gx, gy = to_pixels(*TASK.x_goal[:2])
    r = app.env.goal_radius * SCALE
    ring = [
        pixel(img, gx + dx, gy + dy)
        for dx, dy in ((r - 1, 0), (-(r - 1), 0), (0, r - 1), (0, -(r - 1)))
    ]
    assert ring == [GOAL_COLOUR] * 4  # the circle, where the goal is
    assert pixel(img, gx, gy) == SKY  # ... and hollow
    hx, hy = to_pixels(state[0], state[1] + 0.1)  # inside the hull, above its origin
    assert pixel(img, hx, hy) == HULL_FILL
    assert pixel(img, hx + 3 * SCALE, hy) == SKY  # nothing 3 m to its right


def test_lander_moves_with_the_state(app):
    app.env.reset(seed=2, options={"state": [14.0, 8.0, 0.0, 0.0, 0.0, 0.0]})
    app.draw_scene()
    hx, hy = to_pixels(14.0, 8.1)
    assert pixel(app.window, hx, hy) == HULL_FILL
    assert pixel(app.window, *to_pixels(4.0, 9.1)) == SKY


def test_panel_colours_passed_and_blocked(app):
    app.env.reset(seed=2)
    app.draw_scene()
    app.overlay.panel(
        app.window,
        u_user=np.array([0.8, -0.9]),
        u_opt=np.array([0.6, 0.7]),
        u_applied=np.array([0.8, 0.0]),
        passed=np.array([True, False]),
        header="shared",
        timer=1.0,
    )
    panel = pygame.surfarray.array3d(app.window)[:, 400:].reshape(-1, 3)
    colours = {tuple(c) for c in panel}
    assert {PASSED, OPTIMAL} <= colours
    # A blocked input shows red only where the bar has length: applied 0 draws 1 px.
    assert BLOCKED in colours
