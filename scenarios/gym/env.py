"""A user's Gymnasium environment as a scenario's environment: the observation mapped to the
state, the task's input box, and the episode's outcome from the task file's success rule.

:class:`GymTaskEnv` wraps the environment (``gymnasium.make(ID)`` or the user's factory); it
is an :class:`~scenarios.base.EpisodeEnv`, so it ends episodes, refuses steps after the end
and reports ``info["outcome"]`` as the toolkit's own scenarios do. Everything it needs is one
picklable :class:`EnvConfig`, so a task goes to worker processes as a built-in one does.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import as_array
from scenarios.base import EpisodeEnv
from scenarios.render import Renderer, pygame

__all__ = ["EnvConfig", "GymRenderer", "GymTaskEnv", "StateMap", "SuccessRule", "resolve"]


def resolve(target: str, what: str) -> Any:
    """The object ``"module:attribute"`` names (``attribute`` may be dotted).

    Raises
    ------
    ArgumentError
        Not of that form, the module cannot be imported, or it has no such attribute.
    """
    module, sep, attr = target.partition(":")
    if not sep or not module or not attr:
        raise ArgumentError(f"{what} {target!r} must be 'module:attribute'")
    try:
        obj: Any = importlib.import_module(module)
    except ImportError as exc:
        raise ArgumentError(f"{what} {target!r}: cannot import {module!r} ({exc})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ArgumentError(f"{what} {target!r}: {module!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


@dataclass(frozen=True)
class SuccessRule:
    """A task file's success rule (:data:`scenarios.gym.taskfile.KINDS`) on the state.

    Calling it on a state ``x`` (nx,) tells whether ``x`` is in the success box, the
    ``Task.success`` of the scenario; the environment applies the rule's kind over time.

    Attributes
    ----------
    kind : {"reach", "stay", "rest"}
    low, high : tuple of float
        The success box, state units (``-inf``/``inf``: unbounded).
    hold : int
        ``"reach"``: steps in a row inside the box.
    min_reward : float or None
        ``"rest"``: the environment's last reward must be at least this.
    """

    kind: str
    low: tuple[float, ...]
    high: tuple[float, ...]
    hold: int = 1
    min_reward: float | None = None

    def __call__(self, x: np.ndarray) -> bool:
        x = np.asarray(x, dtype=float)
        return bool(np.all(x >= self.low) and np.all(x <= self.high))


@dataclass(frozen=True)
class EnvConfig:
    """What :class:`GymTaskEnv` needs to make and wrap the environment (all picklable).

    Attributes
    ----------
    env_id : str or None
        A registered Gymnasium ID (``gymnasium.make``); or None, with ``factory``.
    factory : str or None
        ``"module:callable"`` whose call ``(**kwargs)`` returns the environment.
    kwargs : dict
        Arguments of ``gymnasium.make`` or of the factory.
    nx : int
        States.
    matrix, offset : tuple of tuples / tuple, or None
        ``x = matrix @ obs + offset`` (None: ``x = obs``).
    function : str or None
        ``"module:function"``, ``x = function(obs)`` (instead of the matrix).
    u_min, u_max : tuple of float
        The input box (inside the action space).
    success : SuccessRule
    bounds : (low, high) or None
        State bounds; with ``end_outside`` leaving them ends the episode out of bounds.
    end_outside : bool
    max_steps : int
        Steps before a timeout.
    seed : int or None
        None: each reset's seed draws the start; an integer: every episode starts from it.
    options : dict
        ``reset(options=...)`` of the environment.
    """

    env_id: str | None
    factory: str | None
    kwargs: dict[str, Any]
    nx: int
    matrix: tuple[tuple[float, ...], ...] | None
    offset: tuple[float, ...] | None
    function: str | None
    u_min: tuple[float, ...]
    u_max: tuple[float, ...]
    success: SuccessRule
    bounds: tuple[tuple[float, ...], tuple[float, ...]] | None
    end_outside: bool
    max_steps: int
    seed: int | None
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """``gym:ID`` or ``module:factory``, for messages."""
        return f"gym:{self.env_id}" if self.env_id is not None else str(self.factory)

    def make_inner(self, render_mode: str | None = None) -> Any:
        """The wrapped environment (a fresh one)."""
        kwargs = dict(self.kwargs)
        if render_mode is not None:
            kwargs["render_mode"] = render_mode
        if self.env_id is not None:
            return gymnasium.make(self.env_id, max_episode_steps=self.max_steps,
                                  disable_env_checker=True, **kwargs)
        env = resolve(str(self.factory), "scenario factory")(**kwargs)
        if not isinstance(env, gymnasium.Env):
            raise ArgumentError(f"{self.factory} returned {type(env).__name__}, not a "
                                "gymnasium.Env")
        return env

    def state_map(self) -> Callable[[np.ndarray], np.ndarray]:
        """``obs -> x`` (float arrays)."""
        if self.function is not None:
            fn = resolve(self.function, "[state] function")
            return lambda obs: np.asarray(fn(obs), dtype=float)
        if self.matrix is None:
            return lambda obs: np.asarray(obs, dtype=float).ravel()
        M = np.asarray(self.matrix)
        c = np.zeros(self.nx) if self.offset is None else np.asarray(self.offset)
        return lambda obs: M @ np.asarray(obs, dtype=float).ravel() + c


class StateMap:
    """The task's map of observations to states, for recorded observations
    (``Task.extra["observation_to_state"]``): ``(n, nobs) -> (n, nx)``; picklable."""

    def __init__(self, config: EnvConfig) -> None:
        self.config = config

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        one = self.config.state_map()
        X: np.ndarray = np.array([one(o) for o in np.asarray(observations, dtype=float)])
        return X.reshape(len(X), self.config.nx)


class GymRenderer(Renderer):
    """The wrapped environment's own ``rgb_array`` frame, scaled to the window."""

    CAPTION = "mpc-koopman"

    def __init__(self, env: Any, mode: str, fps: int) -> None:
        super().__init__(env, mode, fps)
        inner = env.inner.unwrapped
        dim = getattr(inner, "screen_dim", None)
        width = getattr(inner, "screen_width", dim) or 600
        height = getattr(inner, "screen_height", dim) or 400
        self.viewport = (int(width), int(height))

    def size(self, scale: float = 1.0) -> tuple[int, int]:  # type: ignore[override]
        """``(width, height)`` px of the wrapped environment's frame at ``scale``."""
        return round(self.viewport[0] * scale), round(self.viewport[1] * scale)

    def draw(self, surface: Any, scale: float = 1.0) -> None:
        frame = self.env.inner.render()
        if frame is None:
            return None
        image = pygame.surfarray.make_surface(np.transpose(np.asarray(frame), (1, 0, 2)))
        surface.blit(pygame.transform.smoothscale(image, self.size(scale)), (0, 0))
        return None


class GymTaskEnv(EpisodeEnv):
    """A Gymnasium environment flying a task file's task.

    The observation is the state ``x`` (nx,) (the task file's map of the wrapped
    environment's observation); the action is the input (nu,) in the task's box, refused when
    not finite or of another shape, clipped to the box and cast to the wrapped action space's
    type. An episode ends in ``"success"`` by the success rule, ``"out_of_bounds"`` (``stay``:
    leaving the success box; or leaving the state bounds when ``[bounds] end``), ``"crash"``
    (the wrapped environment ended the episode otherwise) or ``"timeout"`` after
    ``max_steps``. The reward is the wrapped environment's.

    Parameters
    ----------
    config : EnvConfig
    render_mode : {"rgb_array", "human"} or None
        Passed on to the wrapped environment (its ``rgb_array`` frame is drawn).
    max_steps : int, optional
        Steps before a timeout (default the config's).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(self, config: EnvConfig, render_mode: str | None = None,
                 max_steps: int | None = None) -> None:
        self.config = config
        self.render_mode = render_mode
        self.max_steps = int(config.max_steps if max_steps is None else max_steps)
        self._make()
        self.action_space = spaces.Box(np.array(config.u_min), np.array(config.u_max),
                                       dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, (config.nx,), np.float64)
        self.state = np.zeros(config.nx)
        self._inside = 0

    def _make(self) -> None:
        inner_mode = None if self.render_mode is None else "rgb_array"
        self.inner = self.config.make_inner(inner_mode)
        self._map = self.config.state_map()
        fps = self.inner.metadata.get("render_fps")
        if fps:
            self.metadata = dict(self.metadata, render_fps=int(fps))
        self._dtype = getattr(self.inner.action_space, "dtype", np.float64)

    def _state(self, obs: Any) -> np.ndarray:
        x = self._map(obs)
        if x.shape != (self.config.nx,) or not np.isfinite(x).all():
            raise ArgumentError(f"{self.config.label}: the state map gave {x!r} for an "
                                f"observation; expected {self.config.nx} finite numbers")
        return x

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        start = seed if self.config.seed is None else self.config.seed
        obs, _ = self.inner.reset(seed=start, options={**self.config.options, **(options or {})}
                                  or None)
        self.state = self._state(obs)
        self._inside = 0
        self._begin()
        return self.state.copy(), {"outcome": None}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._running:
            self._refuse_step()
        u = as_array(action, "action", shape=(len(self.config.u_min),))
        u = np.clip(u, self.config.u_min, self.config.u_max)
        obs, reward, inner_end, inner_cut, _ = self.inner.step(u.astype(self._dtype))
        self.state = self._state(obs)
        self.steps += 1
        outcome = self._outcome(float(reward), bool(inner_end), bool(inner_cut))
        terminated, truncated, outcome = self._end(outcome)
        return self.state.copy(), float(reward), terminated, truncated, {"outcome": outcome}

    def _outcome(self, reward: float, inner_end: bool, inner_cut: bool) -> str | None:
        """The step's outcome by the success rule (None: the episode goes on)."""
        rule, x = self.config.success, self.state
        inside = rule(x)
        self._inside = self._inside + 1 if inside else 0
        bounds = self.config.bounds
        if self.config.end_outside and bounds is not None and \
                not (np.all(x >= bounds[0]) and np.all(x <= bounds[1])):
            return "out_of_bounds"
        if rule.kind == "reach" and self._inside >= rule.hold:
            return "success"
        if rule.kind == "stay" and not inside:
            return "out_of_bounds"
        if inner_end:
            rested = rule.kind == "rest" and inside and (
                rule.min_reward is None or reward >= rule.min_reward)
            return "success" if rested else "crash"
        if self.steps >= self.max_steps:  # (None: EpisodeEnv._end calls it a timeout)
            return "success" if rule.kind == "stay" else None
        if inner_cut:  # the wrapped environment's own time limit, before ours
            return "success" if rule.kind == "stay" else "timeout"
        return None

    def _make_renderer(self) -> GymRenderer:
        return GymRenderer(self, str(self.render_mode), int(self.metadata["render_fps"]))

    def close(self) -> None:
        """Close the window and the wrapped environment."""
        super().close()
        self.inner.close()

    # -- pickling: the wrapped environment is made again (a fresh one, before any reset) ----
    def __getstate__(self) -> dict[str, Any]:
        state = super().__getstate__()
        for key in ("inner", "_map"):
            state.pop(key, None)
        state["_running"] = False
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._make()
