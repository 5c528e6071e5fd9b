"""The scene the participant program draws above its panel, through the scenario's renderer.

The renderer hook
-----------------
A scenario's environment draws itself onto the program's window through one object,
``env.unwrapped.renderer`` (None when the environment has no render mode), with two methods::

    renderer.size(scale=1.0) -> (width, height)   # int px of the scene at that scale
    renderer.draw(surface, scale=1.0) -> rects    # the current state onto surface, at (0, 0)

``draw`` paints every pixel of the ``size(scale)`` rectangle at the surface's top-left (the
program hands it a subsurface of the window, so nothing is copied), reads the environment's
state without changing it, and touches no display (no ``set_mode``, no ``flip``: the program
shows the frame). ``scale`` multiplies the scenario's pixels per unit; the physics never sees
it. It returns None, or a list of ``pygame.Rect`` on the surface outside which this drawing
equals the renderer's previous one (the moving parts then and now); the program then sends
only those and its panel to the display. A renderer is expected to keep what does not move in
an episode (terrain, track, flags) in a cached surface and blit it, so that a frame costs well
under a millisecond. The environment's own ``render()`` should draw through the same
renderer, so the array a test reads and the window a participant sees are one drawing.
``scenarios.lunar_lander.render`` is the reference implementation; docs/app.md shows a second
scenario adopting it in a few lines (returning None is enough).

An environment without the hook but with ``render_mode="rgb_array"`` is still drawn, by
:class:`ArrayScene`: each frame its ``render()`` array is turned into a surface, scaled and
blitted, which costs a numpy round trip and a scaling per frame.
"""

from __future__ import annotations

from typing import Any

import pygame

from mpc_koopman.core.errors import ArgumentError

__all__ = ["ArrayScene", "scene_renderer"]


def scene_renderer(env: Any) -> Any:
    """The renderer the program draws ``env``'s scene with.

    Parameters
    ----------
    env : gymnasium.Env
        Reset at least once before the first draw.

    Returns
    -------
    object
        ``env.unwrapped.renderer`` when it has ``size`` and ``draw`` (the hook), else an
        :class:`ArrayScene` of ``env``.

    Raises
    ------
    ArgumentError
        ``env`` has neither the hook nor ``render_mode="rgb_array"``.
    """
    hook = getattr(env.unwrapped, "renderer", None)
    if callable(getattr(hook, "draw", None)) and callable(getattr(hook, "size", None)):
        return hook
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ArgumentError(
            f"{type(env.unwrapped).__name__} has no scene renderer (env.unwrapped.renderer "
            f"with size() and draw()) and render_mode {env.render_mode!r}, not 'rgb_array'; "
            "the program cannot draw it"
        )
    return ArrayScene(env)


class ArrayScene:
    """The hook over an environment that only renders ``(H, W, 3)`` arrays.

    Parameters
    ----------
    env : gymnasium.Env
        Made with ``render_mode="rgb_array"``.
    """

    def __init__(self, env: Any) -> None:
        self.env = env
        self._natural: tuple[int, int] | None = None  # (width, height) px of env.render()

    def size(self, scale: float = 1.0) -> tuple[int, int]:
        """``(width, height)`` px of the environment's frame times ``scale``."""
        if self._natural is None:
            h, w = self.env.render().shape[:2]
            self._natural = (w, h)
        return round(self._natural[0] * scale), round(self._natural[1] * scale)

    def draw(self, surface: pygame.Surface, scale: float = 1.0) -> None:
        """Blit ``env.render()`` (scaled to :meth:`size` ``(scale)``) at the surface's top-left;
        returns None (all of it may have changed)."""
        frame = pygame.surfarray.make_surface(self.env.render().swapaxes(0, 1))
        if frame.get_size() != self.size(scale):
            frame = pygame.transform.scale(frame, self.size(scale))
        surface.blit(frame, (0, 0))
        return None
