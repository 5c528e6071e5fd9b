"""``CartPole``: the cart-pole on pymunk as a Gymnasium environment, flying one of two tasks."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import as_array, check_scalar
from scenarios.base import FAILURE_REWARD, SUCCESS_REWARD, EpisodeEnded, EpisodeEnv
from scenarios.cartpole.constants import (
    DT,
    FORCE_MAG,
    FPS,
    MAX_SCALE,
    MAX_START_RATE,
    MAX_START_SPEED,
    START_NOISE,
    STOP_X,
    TASKS,
    X_LIMIT,
)
from scenarios.cartpole.physics import CartPolePhysics
from scenarios.cartpole.success import SuccessTest

__all__ = ["EpisodeEnded", "CartPole", "MAX_EPISODE_STEPS", "MAX_START_ANGLE"]

#: The longest episode a CartPole accepts (max_steps): 33 minutes at 50 Hz.
MAX_EPISODE_STEPS = 100_000
#: Largest |theta| of a start state given to reset: a turn either way, so that the hanging
#: starts drawn about pi lie inside.
MAX_START_ANGLE = 2.0 * math.pi
#: The drawn start's largest |x| (start_noise at MAX_SCALE): x_limit must exceed it.
_MAX_DRAWN_X = MAX_SCALE * START_NOISE
_STATE_NAMES = ("x", "x_dot", "theta", "theta_dot")


class CartPole(EpisodeEnv):
    """A cart on a rail with end stops and a pole on a pin joint, on pymunk, with
    Gymnasium's constants and conventions.

    ## Action space
    ``Box(-1, 1, (1,), float64)``: the force on the cart, clipped to [-1, 1] and times
    ``FORCE_MAG`` = 10 N; a positive input pushes the cart toward +x.

    ## Observation space
    ``Box(-inf, inf, (4,), float64)``: the physical state ``[x, x_dot, theta, theta_dot]``:
    the cart's position on the rail (m, 0 at its centre) and velocity (m/s), the pole's angle
    from upright (rad, positive when it leans toward +x; not wrapped, so it runs on
    continuously through full turns) and its rate (rad/s). Gymnasium's order and signs.

    ## Tasks
    ``task="balance"`` (balance and move): from near upright at the rail's centre, bring the
    cart to the goal (1 m) with the pole up; the episode ends as ``"crash"`` when the pole
    leans beyond 12 degrees (Gymnasium's bound); 500 steps. ``task="swing-up"``: from
    hanging, bring the pole up over the rail's centre and hold it; no angle bound; 1000
    steps. Either succeeds when :class:`~scenarios.cartpole.SuccessTest` (cart near the goal
    and slow, pole within a bound of upright and slow) has held for its ``hold_steps`` steps
    in a row (balance: 0.5 s, swing-up: 2 s; ``constants.TASKS``).

    ## Episode
    A reset draws each state entry uniformly in +-0.05 (times ``start_noise``) about the
    task's start: ``[0, 0, 0, 0]`` (upright) or ``[0, 0, pi, 0]`` (hanging).
    ``reset(options={"state": [x, x_dot, theta, theta_dot]})`` starts from that state
    exactly. A start so given must be finite and lie on the rail: ``|x| < x_limit`` (or
    ``|x| <= 2.6`` m, the end stops, without a bound), ``|x_dot| <= 10`` m/s,
    ``|theta| <= 2 pi``, ``|theta_dot| <= 20`` rad/s (``constants.MAX_START_SPEED``,
    ``MAX_START_RATE``, ``env.MAX_START_ANGLE``); otherwise ``reset`` raises
    :class:`~mpc_koopman.core.errors.ArgumentError` naming the entry, and no episode is running.

    An episode ends (``terminated``) at the first step where the cart's centre leaves
    ``|x| < x_limit`` (``"out_of_bounds"``, Gymnasium's 2.4 m by default), the pole leans
    beyond the task's angle bound (``"crash"``), or the success test has held for its
    ``hold_steps`` (``"success"``); checked in that order. It is cut (``truncated``,
    ``"timeout"``) after ``max_steps`` steps. With ``x_limit=None`` the cart runs into the
    end stops at +-2.6 m, which hold it on the rail. A step after the end raises
    :class:`EpisodeEnded`.

    ## Reward
    ``-dt * (|x - goal| + 1 - cos theta)`` per step (the cart's distance from the goal in m
    plus the pole's height deficit in pole half-lengths), plus 100 on success and -100 on a
    crash or out of bounds. The study uses only the states and the outcome.

    ## Info
    ``"outcome"``: None while running, else one of ``"success"``, ``"crash"``,
    ``"out_of_bounds"``, ``"timeout"``; ``"force"``: the force applied this step (N);
    ``"held"``: steps in a row the success test has held; ``"at_stop"``: an end stop acted
    on the cart this step.

    Parameters
    ----------
    render_mode : {None, "human", "rgb_array"}
    task : {"balance", "swing-up"}
    goal : float, optional
        The cart's goal position (m), inside the bound: ``|goal| < x_limit`` (2.6 m, the end
        stops, without one). Default: the task's (balance 1 m, swing-up 0).
    start_noise : float
        Scale of the random start (1 = Gymnasium's +-0.05, 0 = none), at most 10.
    x_limit : float or None
        The cart's bound (m), in (0.5, 2.6): beyond the largest drawn start, inside the end
        stops. None: no bound.
    max_steps : int, optional
        Steps before a timeout, 1 to ``MAX_EPISODE_STEPS`` = 100 000; default: the task's.

    Raises
    ------
    ArgumentError
        A parameter of the wrong type, not finite, or out of its range; the message names it.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": FPS}

    def __init__(self, render_mode: str | None = None, *, task: str = "balance",
                 goal: float | None = None, start_noise: float = 1.0,
                 x_limit: float | None = X_LIMIT, max_steps: int | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ArgumentError(
                f"render_mode must be None, 'human' or 'rgb_array', got {render_mode!r}")
        if not isinstance(task, str) or task not in TASKS:
            raise ArgumentError(f"task must be one of {sorted(TASKS)}, got {task!r}")
        spec = TASKS[task]
        check_scalar(start_noise, "start_noise", low=0.0, high=MAX_SCALE)
        if x_limit is not None:
            check_scalar(x_limit, "x_limit", low=_MAX_DRAWN_X, low_inclusive=False)
            if x_limit >= STOP_X:
                raise ArgumentError(f"`x_limit == {x_limit}`, must be < {STOP_X} (the end stops)")
        bound = STOP_X if x_limit is None else float(x_limit)
        goal = spec["goal"] if goal is None else goal
        check_scalar(goal, "goal")
        if not abs(goal) < bound:
            raise ArgumentError(f"`goal == {goal}`, must lie inside the bound, |goal| < {bound:g}")
        max_steps = spec["max_steps"] if max_steps is None else max_steps
        check_scalar(max_steps, "max_steps", low=1, high=MAX_EPISODE_STEPS, integer=True)

        self.render_mode = render_mode
        self.task = task
        self.goal = float(goal)
        self.start_noise = float(start_noise)
        self.x_limit = None if x_limit is None else float(x_limit)
        self.theta_limit = spec["theta_limit"]
        self.max_steps = int(max_steps)
        self.success_test = SuccessTest.of(task, self.goal)
        self._start = (0.0, 0.0, math.pi if spec["start"] == "hanging" else 0.0, 0.0)

        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, (4,), np.float64)
        self.physics = CartPolePhysics()
        self.held = 0
        self.force = 0.0

    # -- episode ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; see the class docstring.

        Parameters
        ----------
        seed : int, optional
            Seeds the environment's generator; the episode is then fully determined by the
            actions.
        options : dict, optional
            ``{"state": array_like (4,)}``: start exactly there (see the class docstring).

        Returns
        -------
        obs : ndarray, (4,)
        info : dict

        Raises
        ------
        ArgumentError
            ``seed`` not a non-negative integer; ``options`` not a dict or holding another
            key; a start state that is not finite or lies outside the box of the class
            docstring (the message names its entry). No episode is running afterwards.
        DimensionError
            A start state not of shape (4,).
        """
        self._running, self.outcome = False, None
        if seed is not None:
            seed = int(check_scalar(seed, "seed", low=0, integer=True))
        start = self._start_state(options)
        super().reset(seed=seed)
        # the same draws whatever the options, so a given start leaves the stream as it was
        noise = self.np_random.uniform(-1.0, 1.0, 4) * (START_NOISE * self.start_noise)
        if start is None:
            start = np.array(self._start) + noise
        self.physics.reset(start)
        self.held = 0
        self.force = 0.0
        self._begin()
        if self.render_mode == "human":
            self.render()
        return np.array(self.physics.state), {"outcome": None, "force": 0.0, "held": 0,
                                              "at_stop": self.physics.at_stop}

    def _start_state(self, options):
        """The start state in ``options`` (ndarray (4,)), or None; checked, see :meth:`reset`."""
        if options is None:
            return None
        if not isinstance(options, dict):
            raise ArgumentError(f"options must be a dict or None, got {type(options).__name__}")
        unknown = set(options) - {"state"}
        if unknown:
            raise ArgumentError(f"options may hold 'state' only, got {sorted(map(str, unknown))}")
        if options.get("state") is None:
            return None
        state = as_array(options["state"], "options['state']", shape=(4,))
        x_bound = STOP_X if self.x_limit is None else self.x_limit
        bounds = ((x_bound, self.x_limit is None), (MAX_START_SPEED, True),
                  (MAX_START_ANGLE, True), (MAX_START_RATE, True))
        for i, (value, (bound, closed)) in enumerate(zip(state.tolist(), bounds, strict=True)):
            if not (abs(value) <= bound if closed else abs(value) < bound):
                lo, hi = "[]" if closed else "()"
                raise ArgumentError(f"options['state'][{i}] ({_STATE_NAMES[i]}) == {value}, "
                                    f"must be in {lo}{-bound:.4g}, {bound:.4g}{hi}")
        return state

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance one step of 0.02 s.

        Parameters
        ----------
        action : array_like, (1,)
            The force on the cart, clipped to [-1, 1], in units of 10 N.

        Returns
        -------
        obs : ndarray, (4,)
        reward : float
        terminated, truncated : bool
        info : dict

        Raises
        ------
        DimensionError
            ``action`` is not of shape (1,).
        ArgumentError
            ``action`` holds NaN or inf.
        EpisodeEnded
            The episode has ended (a :class:`~gymnasium.error.ResetNeeded`).
        ResetNeeded
            No episode was started (or the last reset was refused).
        """
        if not self._running:
            self._refuse_step()
        if type(action) is np.ndarray and action.shape == (1,) and action.dtype.kind == "f":
            u = float(action[0])
            if not math.isfinite(u):
                as_array(action, "action", shape=(1,))   # raises, naming the bad entry
        else:
            (u,) = as_array(action, "action", shape=(1,)).tolist()
        self.force = force = min(max(u, -1.0), 1.0) * FORCE_MAG

        phys = self.physics
        state = phys.step(force)
        x, _, theta, _ = state
        self.steps += 1
        test = self.success_test
        self.held = self.held + 1 if test(state) else 0

        reward = -DT * (abs(x - test.goal) + 1.0 - math.cos(theta))
        outcome = None
        if self.x_limit is not None and abs(x) > self.x_limit:
            outcome, reward = "out_of_bounds", reward + FAILURE_REWARD
        elif self.theta_limit is not None and abs(theta) > self.theta_limit:
            outcome, reward = "crash", reward + FAILURE_REWARD
        elif self.held >= test.hold_steps:
            outcome, reward = "success", reward + SUCCESS_REWARD
        terminated, truncated, outcome = self._end(outcome)

        if self.render_mode == "human":
            self.render()
        return (np.array(state), reward, terminated, truncated,
                {"outcome": outcome, "force": force, "held": self.held, "at_stop": phys.at_stop})

    # -- rendering (the hook, render, close and pickling: scenarios.base.EpisodeEnv) -------
    def _make_renderer(self):
        # (imported here: pygame loads only when a scene is drawn)
        from scenarios.cartpole.render import Renderer

        return Renderer(self, self.render_mode, FPS)
