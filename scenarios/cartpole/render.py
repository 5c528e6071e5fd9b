"""Drawing the cart-pole with pygame: the rail and its end stops, the bound, the goal, the cart
and the pole.

:func:`draw` paints a frame on any pygame Surface at any scale; :class:`Renderer` is the
scene renderer hook the participant program draws through (``env.unwrapped.renderer``:
``size(scale)`` and ``draw(surface, scale)``, docs/app.md) and serves ``env.render()`` with
the same drawing, through the shared skeleton (:class:`scenarios.render.Renderer`: the
window, the frame rate and the frame). Works headless (``SDL_VIDEODRIVER=dummy``) for
``"rgb_array"``; ``"human"`` opens a window.
"""

from __future__ import annotations

import math
from typing import Any

from scenarios import render
from scenarios.cartpole.constants import (
    CART_HEIGHT,
    CART_WIDTH,
    POLE_HALF_LENGTH,
    POLE_WIDTH,
    STOP_X,
)
from scenarios.render import pygame

__all__ = ["Renderer", "draw", "to_pixels", "SCALE", "VIEWPORT_W_PX", "VIEWPORT_H_PX"]

SCALE = 100.0                      # pixels per metre
VIEWPORT_W_PX, VIEWPORT_H_PX = 600, 400
RAIL_Y_PX = 260                    # row of the rail (the pivot's height)
BACKGROUND = (250, 250, 250)
RAIL = (60, 60, 60)
STOP = (120, 120, 120)
BOUND = (200, 80, 80)
GOAL_COLOUR = (0, 170, 0)
CART = (30, 30, 30)
POLE = (202, 152, 101)
AXLE = (129, 132, 203)
_STOP_W, _STOP_H = 0.08, 0.3       # m, the buffers' blocks


def to_pixels(x: float, y: float, scale: float = 1.0) -> tuple[float, float]:
    """Screen pixel ``(column, row)`` of world point ``(x, y)`` m at ``scale`` times the
    default size: x along the rail from its centre, y up from the rail; row 0 is the top."""
    return (VIEWPORT_W_PX / 2 + x * SCALE) * scale, (RAIL_Y_PX - y * SCALE) * scale


def _rect(x0, y0, x1, y1, scale):
    """The pygame Rect of the world box [x0, x1] x [y0, y1] (m)."""
    left, top = to_pixels(x0, y1, scale)
    right, bottom = to_pixels(x1, y0, scale)
    return pygame.Rect(round(left), round(top), round(right - left), round(bottom - top))


def draw(surface: Any, env: Any, scale: float = 1.0) -> None:
    """Paint ``env``'s scene (a :class:`~scenarios.cartpole.CartPole`) on ``surface``, a
    pygame Surface of at least ``(600, 400)`` times ``scale`` pixels, from its top-left
    corner.

    The rail runs between the end stops' buffers (where the cart's sides meet them), the
    episode's bound ``x_limit`` (if any) is marked in red across it, the goal in green with
    the success test's band, then the cart, the pole at its state's angle and the axle.
    """
    surface.fill(BACKGROUND, pygame.Rect(0, 0, *Renderer.size(scale)))
    width = max(1, round(2 * scale))
    end = STOP_X + 0.5 * CART_WIDTH
    pygame.draw.line(surface, RAIL, to_pixels(-end, -0.5 * CART_HEIGHT, scale),
                     to_pixels(end, -0.5 * CART_HEIGHT, scale), width)
    for side in (-1.0, 1.0):
        x = side * (end + 0.5 * _STOP_W)
        surface.fill(STOP, _rect(x - 0.5 * _STOP_W, -0.5 * CART_HEIGHT - 0.05,
                                 x + 0.5 * _STOP_W, _STOP_H - 0.5 * CART_HEIGHT, scale))
        if env.x_limit is not None:
            bx = side * env.x_limit
            pygame.draw.line(surface, BOUND, to_pixels(bx, -0.5 * CART_HEIGHT - 0.1, scale),
                             to_pixels(bx, -0.5 * CART_HEIGHT + 0.1, scale), width)
    test = env.success_test
    band = _rect(test.goal - test.x, -0.5 * CART_HEIGHT - 0.04, test.goal + test.x,
                 -0.5 * CART_HEIGHT, scale)
    surface.fill(GOAL_COLOUR, band)
    pygame.draw.line(surface, GOAL_COLOUR, to_pixels(test.goal, -0.5 * CART_HEIGHT, scale),
                     to_pixels(test.goal, 2.2 * POLE_HALF_LENGTH, scale), max(1, round(scale)))

    x, _, theta, _ = env.physics.state
    surface.fill(CART, _rect(x - 0.5 * CART_WIDTH, -0.5 * CART_HEIGHT, x + 0.5 * CART_WIDTH,
                             0.5 * CART_HEIGHT, scale))
    s, c = math.sin(theta), math.cos(theta)
    length, half_w = 2.0 * POLE_HALF_LENGTH, 0.5 * POLE_WIDTH
    corners = [(x - c * half_w, s * half_w), (x + c * half_w, -s * half_w),
               (x + c * half_w + s * length, -s * half_w + c * length),
               (x - c * half_w + s * length, s * half_w + c * length)]
    pygame.draw.polygon(surface, POLE, [to_pixels(px, py, scale) for px, py in corners])
    pygame.draw.circle(surface, AXLE, to_pixels(x, 0.0, scale), half_w * SCALE * scale)


class Renderer(render.Renderer):
    """Draws a :class:`~scenarios.cartpole.CartPole` frame by frame (:func:`draw`), for
    ``env.render()`` and the participant program.

    Parameters
    ----------
    env : CartPole
        The environment it draws.
    mode : {"human", "rgb_array"}
    fps : int
        Frame rate of the ``"human"`` window.
    """

    VIEWPORT = (VIEWPORT_W_PX, VIEWPORT_H_PX)
    CAPTION = "mpc-koopman cart-pole"

    def draw(self, surface: Any, scale: float = 1.0) -> None:
        """The hook: paint the current scene on ``surface`` at ``scale``; None (the whole
        scene may have changed)."""
        draw(surface, self.env, scale)
