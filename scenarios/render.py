"""The renderer skeleton every scenario's renderer derives from: the scene renderer hook
(``size(scale)``, ``draw(surface, scale)``, docs/app.md) and Gymnasium's ``render()`` on it.

A scenario's renderer says how big its scene is (:attr:`Renderer.VIEWPORT`), names its window
(:attr:`Renderer.CAPTION`) and paints its scene in :meth:`Renderer.draw`; the window, the
frame rate and the ``"rgb_array"`` frame are this class's. Works headless
(``SDL_VIDEODRIVER=dummy``) for ``"rgb_array"``; ``"human"`` opens a window.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # a library import stays silent
try:
    import pygame
except ImportError as exc:  # pragma: no cover - pygame is a dependency
    from gymnasium.error import DependencyNotInstalled

    raise DependencyNotInstalled("rendering needs pygame: pip install pygame") from exc

__all__ = ["Renderer", "pygame"]  # (pygame: imported here once, behind the guard above)


class Renderer:
    """Draws an environment's scene frame by frame.

    Parameters
    ----------
    env : gymnasium.Env
        The environment whose state is drawn (read at each draw, never written).
    mode : {"human", "rgb_array"}
    fps : int
        Frame rate of the ``"human"`` window.
    """

    #: ``(width, height)`` px of the scene at scale 1.
    VIEWPORT: tuple[int, int] = (600, 400)
    #: The ``"human"`` window's title.
    CAPTION = "mpc-koopman"

    def __init__(self, env: Any, mode: str, fps: int) -> None:
        self.env = env
        self.mode = mode
        self.fps = fps
        self.window: Any = None
        self.clock: Any = None
        self.surface: Any = None       # render()'s own, at scale 1

    @classmethod
    def size(cls, scale: float = 1.0) -> tuple[int, int]:
        """``(width, height)`` px of the scene at ``scale`` (:attr:`VIEWPORT` at 1)."""
        width, height = cls.VIEWPORT
        return round(width * scale), round(height * scale)

    def draw(self, surface: Any, scale: float = 1.0) -> list[Any] | None:
        """Paint the environment's current scene onto ``surface`` (a pygame Surface of at
        least :meth:`size` ``(scale)`` px), top-left at (0, 0).

        Returns
        -------
        list of pygame.Rect or None
            Where this frame can differ from the previous draw, px of ``surface``; None when
            it all can.
        """
        raise NotImplementedError

    def render(self) -> np.ndarray | None:
        """Draw the scene at scale 1: an ``(H, W, 3)`` uint8 array in ``"rgb_array"`` mode,
        None in ``"human"`` mode (the frame goes to the window)."""
        if self.mode == "human":
            if self.window is None:
                pygame.display.init()
                self.window = pygame.display.set_mode(self.size())
                pygame.display.set_caption(self.CAPTION)
                self.clock = pygame.time.Clock()
            self.draw(self.window)
            pygame.event.pump()
            pygame.display.flip()
            self.clock.tick(self.fps)
            return None
        if self.surface is None:
            self.surface = pygame.Surface(self.size())
        self.draw(self.surface)
        return np.transpose(pygame.surfarray.array3d(self.surface), (1, 0, 2))

    def close(self) -> None:
        """Close the window, if one is open."""
        if self.window is not None:
            pygame.display.quit()
            self.window = None
