"""Drawing the lander with pygame: terrain, pad, goal circle, lander and legs, engine exhaust.

The scene renderer hook
-----------------------
A :class:`Renderer` draws its environment's current scene straight onto any pygame surface,
at any scale (:meth:`Renderer.draw`); :meth:`Renderer.size` says how big that scene is. The
environment exposes it as :attr:`LunarLander.renderer <scenarios.lunar_lander.LunarLander.renderer>`
(made with a render mode), and both its ``render()`` and the participant program draw
through it: ``render()`` onto its own surface, then to an ``(H, W, 3)`` array or a window;
the program onto its window, with no copy and no numpy on the way. This is the protocol
``mpc_koopman.app.scene`` reads (see docs/app.md)::

    renderer = env.unwrapped.renderer        # the env's own; None of it is physics
    w, h = renderer.size(scale)              # px of the scene at that scale
    rects = renderer.draw(surface, scale)    # the current state onto surface, top-left (0, 0);
                                             # where it changed since the last draw, or None

The parts that do not move in an episode (sky, terrain, pad, flags, goal circle) are drawn
once per episode and scale into a cached surface, and each frame blits it and draws the
exhaust and the lander over it. The exhaust particles are drawn only: unlike the original's,
they are not bodies of the physics world, so rendering never changes a trajectory.

The window, the frame rate and ``render()``'s frame are the shared skeleton's
(:class:`scenarios.render.Renderer`). Works headless (``SDL_VIDEODRIVER=dummy``) for
``"rgb_array"``; ``"human"`` opens a window.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium.error import ResetNeeded

from scenarios import render
from scenarios.lunar_lander.constants import (
    DT,
    GRAVITY,
    HELIPAD_X1,
    HELIPAD_X2,
    HULL_POLY,
    SCALE,
    VIEWPORT_H_PX,
    VIEWPORT_W_PX,
)
from scenarios.lunar_lander.physics import LEG_BOX
from scenarios.render import pygame

__all__ = ["Renderer", "to_pixels", "SKY", "GROUND", "GOAL_COLOUR", "HULL_FILL", "LEG_FILL"]

SKY = (12, 14, 40)
GROUND = (205, 205, 210)
PAD = (255, 255, 255)
FLAG = (204, 204, 0)
GOAL_COLOUR = (0, 200, 0)
HULL_FILL = (128, 102, 230)
HULL_EDGE = (77, 77, 128)
LEG_FILL = (150, 130, 235)
MAX_PARTICLES = 300
EXHAUST_SPEED = 6.0        # m/s, exhaust speed relative to the nozzle at full power
TTL_PER_STEP = 0.04        # particle life lost per step (a particle starts with its power)


def to_pixels(x: float, y: float, scale: float = 1.0) -> tuple[float, float]:
    """Screen pixel ``(column, row)`` of world point ``(x, y)`` m at ``scale`` times the
    original's 30 px/m; row 0 is the top."""
    px = SCALE * scale
    return x * px, (VIEWPORT_H_PX - y * SCALE) * scale


def _width(px, scale):
    """A line width of ``px`` at scale 1, at ``scale`` (at least 1 px)."""
    return max(1, round(px * scale))


class Renderer(render.Renderer):
    """Draws a :class:`~scenarios.lunar_lander.LunarLander`'s scene frame by frame.

    Parameters
    ----------
    env : LunarLander
        The environment whose state is drawn (read at each draw, never written).
    mode : {"human", "rgb_array"}
    fps : int
        Frame rate of the ``"human"`` window.
    """

    VIEWPORT = (VIEWPORT_W_PX, VIEWPORT_H_PX)
    CAPTION = "mpc-koopman lunar lander"

    def __init__(self, env: Any, mode: str, fps: int) -> None:
        super().__init__(env, mode, fps)
        self.particles: list[list[float]] = []   # [x, y, vx, vy, ttl]
        self._static: Any = None   # (scale, Surface) of this episode's fixed parts
        self._moving: Any = None   # Rect of the exhaust and the lander at the last draw

    def clear(self) -> None:
        """Forget the last episode: its exhaust and its fixed parts (a new terrain)."""
        self.particles = []
        self._static = None
        self._moving = None

    def emit(self, flames: list[tuple[float, float, float, float, float]],
             state: tuple[float, ...]) -> None:
        """Advance the exhaust by one step and add this step's.

        Parameters
        ----------
        flames : list of tuple
            ``(px, py, jx, jy, power)`` per engine fired: nozzle point (m), impulse on the
            hull (N s), power.
        state : tuple of float, (6,)
            The lander's state; the exhaust leaves with the hull's velocity.
        """
        for p in self.particles:
            p[0] += p[2] * DT
            p[1] += p[3] * DT
            p[3] += GRAVITY * DT
            p[4] -= TTL_PER_STEP
        self.particles = [p for p in self.particles if p[4] > 0.0][-MAX_PARTICLES:]
        for px, py, jx, jy, power in flames:
            norm = math.hypot(jx, jy) or 1.0
            speed = EXHAUST_SPEED * power / norm
            self.particles.append([px, py, state[3] - jx * speed, state[4] - jy * speed, power])

    # -- the hook (size: the skeleton's, 600 x 400 px at scale 1) ---------------------------
    def draw(self, surface: Any, scale: float = 1.0) -> list[Any] | None:
        """Draw the environment's current scene onto ``surface``, top-left at (0, 0).

        Parameters
        ----------
        surface : pygame.Surface
            At least :meth:`size` ``(scale)`` px; a window, a subsurface of one, any surface.
        scale : float
            Pixels per metre over the original's 30 (> 0).

        Returns
        -------
        list of pygame.Rect or None
            Where this frame can differ from the previous draw at the same scale in the same
            episode (the exhaust and the lander then and now), px of ``surface``; None when
            it all can (the first draw of an episode or of a scale).

        Raises
        ------
        gymnasium.error.ResetNeeded
            The environment was never reset (there is no terrain to draw).
        """
        if self.env.terrain is None:
            raise ResetNeeded("call reset() before drawing the scene")
        fresh = self._static is None or self._static[0] != scale
        surface.blit(self._static_layer(scale), (0, 0))
        radius = _width(2, scale)
        drawn = []
        for x, y, _, _, ttl in self.particles:
            heat = max(0.2, min(1.0, ttl))
            colour = (255, int(255 * heat * 0.8), int(255 * heat * 0.3))
            drawn.append(pygame.draw.circle(surface, colour, to_pixels(x, y, scale), radius))

        phys, edge = self.env.physics, _width(1, scale)
        # Chipmunk's bodies lag the reported state by one position update (see physics.py).
        for leg in phys.legs:
            (lx, ly), (lvx, lvy) = leg.position, leg.velocity
            points = _polygon(LEG_BOX, lx + lvx * DT, ly + lvy * DT,
                              leg.angle + leg.angular_velocity * DT, scale)
            drawn.append(pygame.draw.polygon(surface, LEG_FILL, points))
            drawn.append(pygame.draw.polygon(surface, HULL_EDGE, points, edge))
        x, y, th = phys.state[:3]
        hull = _polygon(HULL_POLY, x, y, th, scale)
        drawn.append(pygame.draw.polygon(surface, HULL_FILL, hull))
        drawn.append(pygame.draw.polygon(surface, HULL_EDGE, hull, edge))

        moving, before = drawn[0].unionall(drawn[1:]), self._moving
        self._moving = moving
        return None if fresh or before is None else [moving.union(before).clip(surface.get_rect())]

    def _static_layer(self, scale):
        """The episode's fixed parts at ``scale``: drawn on the first call, then kept."""
        if self._static is not None and self._static[0] == scale:
            return self._static[1]
        env = self.env
        surf = pygame.Surface(self.size(scale))
        surf.fill(SKY)
        xs, ys = env.terrain
        w, h = surf.get_size()
        ground = [to_pixels(x, y, scale) for x, y in zip(xs, ys, strict=True)]
        pygame.draw.polygon(surf, GROUND, [(0, h), *ground, (w, h)])
        pad_y = float(np.interp(0.5 * (HELIPAD_X1 + HELIPAD_X2), xs, ys))
        pygame.draw.line(surf, PAD, to_pixels(HELIPAD_X1, pad_y, scale),
                         to_pixels(HELIPAD_X2, pad_y, scale), _width(3, scale))
        for fx in (HELIPAD_X1, HELIPAD_X2):
            bx, by = to_pixels(fx, pad_y, scale)
            top = by - 50 * scale
            pygame.draw.line(surf, PAD, (bx, by), (bx, top), _width(1, scale))
            pygame.draw.polygon(
                surf, FLAG, [(bx, top), (bx, top + 10 * scale), (bx + 25 * scale, top + 5 * scale)])
        pygame.draw.circle(surf, GOAL_COLOUR, to_pixels(*env.goal, scale),
                           env.goal_radius * SCALE * scale, _width(2, scale))
        self._static = (scale, surf)
        return surf


def _polygon(vertices, x, y, angle, scale):
    c, s = math.cos(angle), math.sin(angle)
    return [to_pixels(x + c * vx - s * vy, y + s * vx + c * vy, scale) for vx, vy in vertices]
