"""Drawing the lander with pygame: terrain, pad, goal circle, lander and legs, engine exhaust.

Works headless (``SDL_VIDEODRIVER=dummy``) for ``"rgb_array"``; ``"human"`` opens a window.
The exhaust particles are drawn only: unlike the original's, they are not bodies of the
physics world, so rendering never changes a trajectory.
"""

import math
import os

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # a library import stays silent
try:
    import pygame
except ImportError as exc:  # pragma: no cover - pygame is a dependency
    from gymnasium.error import DependencyNotInstalled

    raise DependencyNotInstalled("rendering needs pygame: pip install pygame") from exc

from .constants import (
    DT,
    GRAVITY,
    HELIPAD_X1,
    HELIPAD_X2,
    HULL_POLY,
    SCALE,
    VIEWPORT_H_PX,
    VIEWPORT_W_PX,
)
from .physics import LEG_BOX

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


def to_pixels(x, y):
    """Screen pixel ``(column, row)`` of world point ``(x, y)`` m; row 0 is the top."""
    return x * SCALE, VIEWPORT_H_PX - y * SCALE


def _polygon(vertices, x, y, angle):
    c, s = math.cos(angle), math.sin(angle)
    return [to_pixels(x + c * vx - s * vy, y + s * vx + c * vy) for vx, vy in vertices]


class Renderer:
    """Draws a :class:`~scenarios.lunar_lander.LunarLander` frame by frame.

    Parameters
    ----------
    mode : {"human", "rgb_array"}
    fps : int
        Frame rate of the ``"human"`` window.
    """

    def __init__(self, mode, fps):
        self.mode = mode
        self.fps = fps
        self.window = None
        self.clock = None
        self.surface = pygame.Surface((VIEWPORT_W_PX, VIEWPORT_H_PX))
        self.particles = []        # [x, y, vx, vy, ttl]

    def clear(self):
        """Forget the exhaust of the last episode."""
        self.particles = []

    def emit(self, flames, state):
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

    def render(self, env):
        """Draw ``env``'s scene: an ``(400, 600, 3)`` uint8 array in ``"rgb_array"`` mode, None
        in ``"human"`` mode (the frame goes to the window)."""
        surf = self.surface
        surf.fill(SKY)
        xs, ys = env.terrain
        ground = [to_pixels(x, y) for x, y in zip(xs, ys, strict=False)]
        pygame.draw.polygon(
            surf, GROUND, [(0, VIEWPORT_H_PX), *ground, (VIEWPORT_W_PX, VIEWPORT_H_PX)])
        pad_y = float(np.interp(0.5 * (HELIPAD_X1 + HELIPAD_X2), xs, ys))
        pygame.draw.line(surf, PAD, to_pixels(HELIPAD_X1, pad_y), to_pixels(HELIPAD_X2, pad_y), 3)
        for fx in (HELIPAD_X1, HELIPAD_X2):
            bx, by = to_pixels(fx, pad_y)
            pygame.draw.line(surf, PAD, (bx, by), (bx, by - 50), 1)
            pygame.draw.polygon(surf, FLAG, [(bx, by - 50), (bx, by - 40), (bx + 25, by - 45)])

        gx, gy = to_pixels(*env.goal)
        pygame.draw.circle(surf, GOAL_COLOUR, (gx, gy), env.goal_radius * SCALE, 2)

        for x, y, _, _, ttl in self.particles:
            heat = max(0.2, min(1.0, ttl))
            colour = (255, int(255 * heat * 0.8), int(255 * heat * 0.3))
            pygame.draw.circle(surf, colour, to_pixels(x, y), 2)

        phys = env.physics
        # Chipmunk's bodies lag the reported state by one position update (see physics.py).
        for leg in phys.legs:
            (lx, ly), (lvx, lvy) = leg.position, leg.velocity
            points = _polygon(LEG_BOX, lx + lvx * DT, ly + lvy * DT,
                              leg.angle + leg.angular_velocity * DT)
            pygame.draw.polygon(surf, LEG_FILL, points)
            pygame.draw.polygon(surf, HULL_EDGE, points, 1)
        x, y, th = phys.state[:3]
        hull = _polygon(HULL_POLY, x, y, th)
        pygame.draw.polygon(surf, HULL_FILL, hull)
        pygame.draw.polygon(surf, HULL_EDGE, hull, 1)

        if self.mode == "human":
            if self.window is None:
                pygame.display.init()
                self.window = pygame.display.set_mode((VIEWPORT_W_PX, VIEWPORT_H_PX))
                pygame.display.set_caption("mpc-koopman lunar lander")
                self.clock = pygame.time.Clock()
            self.window.blit(surf, (0, 0))
            pygame.event.pump()
            pygame.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(pygame.surfarray.array3d(surf), (1, 0, 2))

    def close(self):
        """Close the window, if one is open."""
        if self.window is not None:
            pygame.display.quit()
            self.window = None
