"""What every scenario's single environment shares: how an episode ends, and the renderer
hook.

An environment of a scenario derives from :class:`EpisodeEnv`: its ``reset`` calls
:meth:`EpisodeEnv._begin` once the start is accepted, its ``step`` calls
:meth:`EpisodeEnv._refuse_step` when no episode is running and ends with
:meth:`EpisodeEnv._end` on the step's outcome (None while running); it names its renderer
in :meth:`EpisodeEnv._make_renderer` (a :class:`scenarios.render.Renderer`). A step after
the end raises :class:`EpisodeEnded`, one class for every scenario.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.error import ResetNeeded

__all__ = ["EpisodeEnded", "EpisodeEnv", "FAILURE_REWARD", "OUTCOMES", "SUCCESS_REWARD"]

#: The outcomes of an episode, in ``info["outcome"]`` once it has ended.
OUTCOMES = ("success", "crash", "out_of_bounds", "timeout")
#: Added to the step's reward on success, and on a crash or out of bounds.
SUCCESS_REWARD = 100.0
FAILURE_REWARD = -100.0


class EpisodeEnded(ResetNeeded, RuntimeError):
    """``step()`` after the episode ended (terminated or truncated): call ``reset()`` first.

    Gymnasium leaves a step after the end undefined; the scenarios' environments refuse it,
    so that a log can never run on past its outcome. A :class:`gymnasium.error.ResetNeeded`
    (as a step before the first reset raises) and a ``RuntimeError``.
    """


class EpisodeEnv(gym.Env):
    """A Gymnasium environment whose episodes end by an outcome or a timeout, and that draws
    through a renderer hook.

    Attributes
    ----------
    steps : int
        Steps of the current (or last) episode.
    max_steps : int
        Steps before a timeout (set by the subclass).
    outcome : str or None
        None while the episode runs (or before any), else one of :data:`OUTCOMES`.
    render_mode : str or None
    """

    steps: int = 0
    max_steps: int
    outcome: str | None = None
    render_mode: str | None = None
    _running: bool = False          # an episode was started and has not ended
    _started: bool = False          # a reset has succeeded at least once (render)
    _renderer: Any = None

    # -- episode ---------------------------------------------------------------------------
    def _begin(self) -> None:
        """A reset was accepted: the episode runs from step 0."""
        self.steps = 0
        self.outcome = None
        self._running = self._started = True

    def _refuse_step(self) -> None:
        """Raise what a step with no episode running raises.

        Raises
        ------
        EpisodeEnded
            The episode has ended (its outcome is known).
        ResetNeeded
            No episode was started, or the last reset was refused.
        """
        if self.outcome is not None:
            raise EpisodeEnded(f"the episode ended ({self.outcome}) after {self.steps} "
                               "steps; call reset() before step()")
        raise ResetNeeded("call reset() before step()")

    def _end(self, outcome: str | None) -> tuple[bool, bool, str | None]:
        """Close the step (``steps`` already counts it) on its ``outcome`` (None: none).

        Returns
        -------
        terminated, truncated : bool
            ``outcome`` is not None; it is None and ``steps`` reached ``max_steps``.
        outcome : str or None
            The episode's outcome: ``outcome``, ``"timeout"`` when truncated, else None.
        """
        terminated = outcome is not None
        truncated = not terminated and self.steps >= self.max_steps
        if truncated:
            outcome = "timeout"
        self.outcome = outcome
        if outcome is not None:
            self._running = False
        return terminated, truncated, outcome

    # -- rendering -------------------------------------------------------------------------
    def _make_renderer(self) -> Any:
        """The scenario's :class:`~scenarios.render.Renderer` of this environment."""
        raise NotImplementedError

    def _get_renderer(self) -> Any:
        if self._renderer is None:
            self._renderer = self._make_renderer()
        return self._renderer

    @property
    def renderer(self) -> Any:
        """The scene renderer hook (a :class:`~scenarios.render.Renderer`: ``size(scale)``,
        ``draw(surface, scale)``, docs/app.md), what :meth:`render` and the participant
        program draw with; None without a render mode."""
        return None if self.render_mode is None else self._get_renderer()

    def render(self) -> Any:
        """Draw the scene: an ``(H, W, 3)`` uint8 array in ``"rgb_array"`` mode, a window
        frame in ``"human"`` mode, nothing (with a warning) without a render mode.

        Raises
        ------
        ResetNeeded
            No reset has succeeded yet.
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if not self._started:
            raise ResetNeeded("call reset() before render()")
        return self._get_renderer().render()

    def close(self) -> None:
        """Close the window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- pickling: the pygame surfaces stay behind; a renderer is made again on demand ----
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state
