"""The participant program draws the scene where the state says, at every scale, and the
inputs panel with the gate's decision per input."""

import numpy as np
import pygame
import pytest

from mpc_koopman import SharedController, gating
from mpc_koopman.app.hud import DECISIONS
from mpc_koopman.app.inputs import InputConfig, UserInput
from mpc_koopman.app.loop import App
from mpc_koopman.app.overlay import (
    BLENDED,
    BLOCKED,
    DECISION_COLOURS,
    FILTERED,
    OPTIMAL,
    PASSED,
    REPLACED,
    USER,
)
from mpc_koopman.core.errors import ArgumentError
from scenarios.lunar_lander import make_task
from scenarios.lunar_lander.constants import SCALE
from scenarios.lunar_lander.render import GOAL_COLOUR, HULL_FILL, SKY, to_pixels

TASK = make_task()


def make_app(scale=1.0):
    pygame.init()
    env = TASK.make_env(render_mode="rgb_array")
    return App(env, UserInput(InputConfig.load(None, 2), 50.0), TASK.input_names, pace=None,
               scale=scale)


@pytest.fixture
def app():
    a = make_app()
    yield a
    a.close()


def pixel(img, x, y):
    return tuple(img.get_at((int(round(x)), int(round(y)))))[:3]


@pytest.mark.parametrize("scale", [1.0, 1.5, 2.0])
def test_frame_png_shows_goal_and_lander(scale, tmp_path):
    app = make_app(scale)
    try:
        state = [4.0, 9.0, 0.0, 0.0, 0.0, 0.0]
        app.env.reset(seed=2, options={"state": state})
        app.draw_scene()
        app.show()
        app.screenshot(tmp_path / "frame.png")
        height = app.overlay.height
    finally:
        app.close()
    img = pygame.image.load(str(tmp_path / "frame.png"))
    assert img.get_size() == (round(600 * scale), round(400 * scale) + height)
    gx, gy = to_pixels(*TASK.x_goal[:2], scale)
    r = app.env.goal_radius * SCALE * scale
    ring = [
        pixel(img, gx + dx, gy + dy)
        for dx, dy in ((r - 1, 0), (-(r - 1), 0), (0, r - 1), (0, -(r - 1)))
    ]
    assert ring == [GOAL_COLOUR] * 4  # the circle, where the goal is
    assert pixel(img, gx, gy) == SKY  # ... and hollow
    hx, hy = to_pixels(state[0], state[1] + 0.1, scale)  # inside the hull, above its origin
    assert pixel(img, hx, hy) == HULL_FILL
    assert pixel(img, hx + 3 * SCALE * scale, hy) == SKY  # nothing 3 m to its right


def test_the_scene_is_the_envs_own_drawing(app):
    """The window shows what env.render() returns: one renderer, drawn onto the window."""
    assert app.renderer is app.env.unwrapped.renderer
    app.env.reset(seed=4)
    for _ in range(15):  # some exhaust in the picture
        app.env.step(np.array([1.0, 0.8]))
    app.draw_scene()
    shown = pygame.surfarray.array3d(app.window)[:600, :400].swapaxes(0, 1)
    np.testing.assert_array_equal(shown, app.env.render())


def test_lander_moves_with_the_state(app):
    app.env.reset(seed=2, options={"state": [14.0, 8.0, 0.0, 0.0, 0.0, 0.0]})
    app.draw_scene()
    hx, hy = to_pixels(14.0, 8.1)
    assert pixel(app.window, hx, hy) == HULL_FILL
    assert pixel(app.window, *to_pixels(4.0, 9.1)) == SKY


def bar_colours(app, i, k):
    """The colours drawn in bar ``k`` (0 you, 1 u*, 2 sent) of input ``i``."""
    lay = app.overlay.layout
    box = lay.bars[i]
    top = box.top + k * lay.pitch
    area = pygame.surfarray.array3d(app.window)[box.left:box.right, top:top + lay.bar_h]
    return {tuple(int(v) for v in c) for c in area.reshape(-1, 3)}


def word_colours(app, i):
    rect = app.overlay.layout.decisions[i]
    area = pygame.surfarray.array3d(app.window)[rect.left:rect.right, rect.top:rect.bottom]
    return {tuple(int(v) for v in c) for c in area.reshape(-1, 3)}


@pytest.mark.parametrize("decisions, colours", [
    (("passed", "blocked"), (PASSED, BLOCKED)),
    (("replaced", "passed"), (REPLACED, PASSED)),
    (("blended", "filtered"), (BLENDED, FILTERED)),
])
def test_panel_shows_each_decision(app, decisions, colours):
    app.env.reset(seed=2)
    app.draw_scene()
    app.overlay.panel(
        app.window,
        u_user=np.array([0.8, -0.9]),
        u_opt=np.array([0.6, 0.7]),
        u_applied=np.array([0.8, 0.0]),
        decisions=decisions,
        header="shared",
        timer=1.0,
    )
    for i, colour in enumerate(colours):
        assert USER in bar_colours(app, i, 0)
        assert OPTIMAL in bar_colours(app, i, 1)
        assert colour in bar_colours(app, i, 2)  # the sent bar, even at 0 (1 px)
        others = set(DECISION_COLOURS.values()) - {colour}
        assert colour in word_colours(app, i) and not others & word_colours(app, i)


def test_without_a_gate_no_gray_bar_and_no_word(app):
    app.overlay.panel(app.window, u_user=np.array([0.5, 0.5]), u_opt=None,
                      u_applied=np.array([0.5, 0.5]), decisions=None, header="user", timer=0.0)
    assert OPTIMAL not in bar_colours(app, 0, 1)
    assert PASSED in bar_colours(app, 0, 2)
    assert not set(DECISION_COLOURS.values()) & word_colours(app, 0)


def test_every_decision_has_a_colour_of_its_own():
    """The panel lists the gates' words (:data:`mpc_koopman.shared.gates.DECISIONS`), each
    in a colour of its own."""
    assert DECISIONS is gating.DECISIONS
    assert list(DECISION_COLOURS) == list(DECISIONS)
    colours = set(DECISION_COLOURS.values())
    assert len(colours) == len(DECISIONS) and not colours & {USER, OPTIMAL}


class _Fixed:
    """A controller whose u* is fixed."""

    u_min, u_max = np.array([-1.0, -1.0]), np.array([1.0, 1.0])

    def control(self, x, x_ref):
        return np.array([0.4, 0.6])


@pytest.mark.parametrize("spec, want", [
    ("half-plane", ("passed", "blocked")),
    ("replace", ("passed", "replaced")),
    ("magnitude:delta=0.3", ("limited", "limited")),
    ("blend:alpha=0.5", ("blended", "blended")),
    ("user-only", ("passed", "passed")),
    ("autonomy", ("replaced", "replaced")),
])
def test_the_panel_shows_what_the_gate_said(app, spec, want):
    """The panel gets the SharedController's decision, the gate's own words, and colours
    each input's word by it."""
    shared = SharedController(_Fixed(), gating.get(spec), np.zeros(2))
    u_user = np.array([0.9, -0.8])
    u, info = shared.step(np.zeros(2), u_user)
    assert shared.decision == want
    app.overlay.panel(app.window, u_user=u_user, u_opt=info["u_opt"], u_applied=u,
                      decisions=shared.decision, header="shared", timer=1.0)
    for i, word in enumerate(want):
        assert DECISION_COLOURS[word] in word_colours(app, i)


@pytest.mark.parametrize("scale, match", [
    (0.5, r"`scale == 0.5`, must be >= 1.0"),
    (5, r"`scale == 5`, must be <= 4.0"),
    (float("nan"), "scale"),
    ("2", "scale must be a real number"),
    (True, "scale must be a real number"),
])
def test_bad_scale_is_refused(scale, match):
    pygame.init()
    env = TASK.make_env(render_mode="rgb_array")
    with pytest.raises(ArgumentError, match=match):
        App(env, UserInput(InputConfig.load(None, 2), 50.0), TASK.input_names, scale=scale)
