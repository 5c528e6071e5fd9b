"""``LunarLander``: the classic lander as a Gymnasium environment on pymunk, flying the paper's
task."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.core.validation import as_array, check_scalar
from scenarios.base import FAILURE_REWARD, SUCCESS_REWARD, EpisodeEnded, EpisodeEnv
from scenarios.lunar_lander.constants import (
    DT,
    FPS,
    GOAL,
    GOAL_RADIUS,
    INITIAL_FORCE,
    ITERATIONS,
    MAX_EPISODE_STEPS,
    MAX_ITERATIONS,
    MAX_SCALE,
    MAX_START_RATE,
    MAX_START_SPEED,
    MAX_STEPS,
    SCALE,
    START_NOISE_ANGLE,
    START_NOISE_XY,
    START_X,
    START_Y,
    START_Y_MAX,
    SUCCESS_DIST,
    SUCCESS_OMEGA,
    SUCCESS_VX,
    SUCCESS_VY,
    TURBULENCE_POWER,
    WIND_POWER,
    H,
    W,
)
from scenarios.lunar_lander.engines import main_power, side_power
from scenarios.lunar_lander.physics import LanderPhysics, outline
from scenarios.lunar_lander.success import SuccessTest, crashed, out_of_bounds
from scenarios.lunar_lander.terrain import clearance, terrain

__all__ = ["EpisodeEnded", "LunarLander", "gust"]

CONTACTS = ("hull", "legs")
_DISPERSION_BLOCK = 1024         # dispersion uniforms drawn at a time (two per step)
_STATE_NAMES = ("x", "y", "theta", "vx", "vy", "omega")


def gust(k: int) -> float:
    """The original's wind (and turbulence) profile at step index ``k`` (int): in (-1, 1),
    ``tanh(sin(2 c k) + sin(pi c k))`` with ``c = 0.01``, never periodic in ``k``."""
    return math.tanh(math.sin(0.02 * k) + math.sin(0.01 * math.pi * k))


class LunarLander(EpisodeEnv):
    """The Box2D lunar lander rebuilt on pymunk, flying the paper's task.

    ## Action space
    ``Box(-1, 1, (2,), float64)``: ``[u_main, u_rot]``, each clipped to [-1, 1] as the original
    does. The main engine is off for ``u_main <= 0`` and fires at ``(u_main + 1) / 2`` = 50 to
    100 % power above; the side engines are off for ``|u_rot| <= 0.5`` and fire at ``|u_rot|``
    power above, ``u_rot > 0`` turning the lander clockwise and pushing it to +x.

    ## Observation space
    ``Box(-inf, inf, (6,), float64)``: the physical state ``[x, y, theta, vx, vy, omega]`` in
    world units, as the original reports it: the hull's body origin (m, not its centre of
    mass, which sits 0.1013 m above the origin along the body axis), its angle (rad,
    counter-clockwise), its centre-of-mass velocity (m/s) and rotation rate (rad/s).

    ## Episode
    A reset draws the terrain, a start ``(10, 13.333)`` offset by up to ``(0.2, 0.2)`` m and
    0.05 rad (times ``start_noise``), and the original's push: a force of up to 1000 N per axis
    for one step (times ``initial_push``), i.e. a start velocity of up to about 4 m/s shared by
    hull and legs. ``reset(options={"state": [x, y, theta, vx, vy, omega]})`` starts from that
    state exactly, with no push. The returned observation is the start state itself (the
    original took a first step inside ``reset``).

    A start state given so must be finite and lie in the world: ``0 < x < 20`` m,
    ``y <= 26.67`` m (twice the screen's height), ``|theta| <= pi``, ``|vx|, |vy| <= 25`` m/s,
    ``|omega| <= 20`` rad/s (``constants.START_Y_MAX``, ``MAX_START_SPEED``,
    ``MAX_START_RATE``), and above the ground, the episode's terrain line (which the seed
    draws), with the lander placed at the start's position and angle, legs hinged at rest: no
    point of the hull may lie below the line (touching it is allowed) and no leg wholly below
    it (all four corners). A leg that crosses the line starts in contact, as on landing:
    Chipmunk pushes it out in the first step, a leg contact (a crash under the paper's rule).
    Otherwise ``reset`` raises :class:`~mpc_koopman.core.errors.ArgumentError` naming the entry;
    a refused reset leaves no episode running. The drawn start always lies in that box, high
    above any terrain.

    An episode ends (``terminated``) at the first step where a contact named in ``crash_on``
    touches the ground (``"crash"``), the hull origin leaves ``0 < x < 20`` (``"out_of_bounds"``),
    or the success test holds (``"success"``; as in the authors' code it ends the episode at
    once, so a policy meant to hold the goal is judged by the same test step after step). It is
    cut (``truncated``, ``"timeout"``) after ``max_steps`` steps. Sleeping bodies do not end
    an episode (the original's "at rest" rule is not part of the task). A step after the end
    raises :class:`EpisodeEnded` (Gymnasium leaves it undefined).

    ## Reward
    ``-d * dt`` per step, ``d`` the distance (m) of the hull origin from the goal, so a return
    is minus the time-integrated distance (m s); plus 100 on success and -100 on a crash or
    out of bounds. The study uses only the states and the outcome.

    ## Info
    ``"legs"``: (bool, bool), ground contact of the legs in the original's order (``legs[0]``
    hangs on the +x side); ``"outcome"``: None while running, else one of ``"success"``,
    ``"crash"``, ``"out_of_bounds"``, ``"timeout"``; ``"engine"``: (main, side), the powers
    applied this step (main 0 or 0.5..1, side signed, 0 or 0.5..1 in magnitude).

    Parameters
    ----------
    render_mode : {None, "human", "rgb_array"}
    dispersion : float
        Scale of the engines' random nozzle offsets (1 = the original, 0 = none), at most
        ``constants.MAX_SCALE`` = 5, as the four scales below.
    initial_push : float
        Scale of the random push at the start (1 = the original, 0 = none).
    start_noise : float
        Scale of the random start offset (1 = the paper's fork, 0 = none).
    wind, turbulence : float
        Scales of the original's optional wind force (1 = 15 N) and turbulence torque
        (1 = 1.5 N m); 0 = off, the original's default. Both act only while no leg touches
        the ground.
    goal : tuple of float, (2,)
        Goal position, m, inside the screen: ``0 < x < 20``, ``0 < y < 13.333``.
    goal_radius : float
        Radius of the goal circle drawn, m, in (0, 20].
    max_steps : int
        Steps before a timeout, 1 to ``constants.MAX_EPISODE_STEPS`` = 100 000.
    success_dist, success_vx, success_vy, success_omega : float
        Thresholds of the success test (see :class:`~scenarios.lunar_lander.SuccessTest`),
        finite and > 0 (m, m/s, m/s, rad/s).
    crash_on : tuple of {"hull", "legs"}
        Ground contacts that end a trial as a crash: the paper's task, the default, any; the
        original, ``("hull",)``; ``()`` lets the lander land and rest.
    iterations : int
        pymunk solver iterations per step, 1 to ``constants.MAX_ITERATIONS`` = 1000 (a
        step's cost grows with them).

    Raises
    ------
    ArgumentError
        A parameter of the wrong type, not finite, or out of its range; the message names it.
    DimensionError
        ``goal`` not of shape (2,).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": FPS}

    def __init__(self, render_mode: str | None = None, *, dispersion: float = 1.0,
                 initial_push: float = 1.0, start_noise: float = 1.0, wind: float = 0.0,
                 turbulence: float = 0.0, goal: Any = GOAL, goal_radius: float = GOAL_RADIUS,
                 max_steps: int = MAX_STEPS, success_dist: float = SUCCESS_DIST,
                 success_vx: float = SUCCESS_VX, success_vy: float = SUCCESS_VY,
                 success_omega: float = SUCCESS_OMEGA, crash_on: Any = CONTACTS,
                 iterations: int = ITERATIONS) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ArgumentError(
                f"render_mode must be None, 'human' or 'rgb_array', got {render_mode!r}")
        for name, value in (("dispersion", dispersion), ("initial_push", initial_push),
                            ("start_noise", start_noise), ("wind", wind),
                            ("turbulence", turbulence)):
            check_scalar(value, name, low=0.0, high=MAX_SCALE)
        for name, value in (("success_dist", success_dist), ("success_vx", success_vx),
                            ("success_vy", success_vy), ("success_omega", success_omega)):
            check_scalar(value, name, low=0.0, low_inclusive=False)
        check_scalar(goal_radius, "goal_radius", low=0.0, low_inclusive=False, high=W)
        check_scalar(max_steps, "max_steps", low=1, high=MAX_EPISODE_STEPS, integer=True)
        check_scalar(iterations, "iterations", low=1, high=MAX_ITERATIONS, integer=True)
        if isinstance(crash_on, str) or not isinstance(crash_on, (tuple, list, set, frozenset)):
            raise ArgumentError(
                f"crash_on must be a tuple of names from {CONTACTS}, got {type(crash_on).__name__}")
        crash_on = tuple(crash_on)
        if any(c not in CONTACTS for c in crash_on):
            raise ArgumentError(f"crash_on must hold names from {CONTACTS}, got {crash_on!r}")
        goal = tuple(float(g) for g in as_array(goal, "goal", shape=(2,)))
        if not (0.0 < goal[0] < W and 0.0 < goal[1] < H):
            raise ArgumentError(f"goal == {goal}, must lie inside the screen, "
                                f"0 < x < {W:g} and 0 < y < {H:.4g}")

        self.render_mode = render_mode
        self.dispersion = float(dispersion)
        self.initial_push = float(initial_push)
        self.start_noise = float(start_noise)
        self.wind = float(wind)
        self.turbulence = float(turbulence)
        self.goal = goal
        self.goal_radius = float(goal_radius)
        self.max_steps = int(max_steps)
        self.crash_on = crash_on
        self.success_test = SuccessTest(goal, float(success_dist), float(success_vx),
                                        float(success_vy), float(success_omega))

        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, (6,), np.float64)
        self.physics = LanderPhysics(iterations)
        self.terrain: tuple[np.ndarray, np.ndarray] | None = None
        self._dispersion: list[float] = []
        self._wind_idx = self._torque_idx = 0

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
            ``{"state": array_like (6,)}``: start exactly there, with no push; the state must
            lie in the world and clear of the ground (see the class docstring).

        Returns
        -------
        obs : ndarray, (6,)
        info : dict

        Raises
        ------
        ArgumentError
            ``seed`` not a non-negative integer; ``options`` not a dict or holding another
            key; a start state that is not finite, outside the world or below the ground (the
            message names its entry). No episode is running afterwards.
        DimensionError
            A start state not of shape (6,).
        """
        self._running, self.outcome = False, None
        if seed is not None:
            seed = int(check_scalar(seed, "seed", low=0, integer=True))
        start = self._start_state(options)
        super().reset(seed=seed)
        rng = self.np_random
        # The same draws in the same order whatever the scales, so that switching one source
        # of randomness off leaves the others as they were.
        xs, ys = terrain(rng)
        noise = rng.uniform(-1.0, 1.0, 3) * self.start_noise
        push = rng.uniform(-INITIAL_FORCE, INITIAL_FORCE, 2) * self.initial_push
        self._wind_idx, self._torque_idx = (int(k) for k in rng.integers(-9999, 9999, 2))
        self._dispersion = []

        if start is not None:
            self._check_clear_of_ground(start, xs, ys)
            state = start
        else:
            total_mass = self.physics.mass + sum(leg.mass for leg in self.physics.legs)
            vx, vy = push * DT / total_mass
            state = (START_X + START_NOISE_XY * noise[0], START_Y + START_NOISE_XY * noise[1],
                     START_NOISE_ANGLE * noise[2], vx, vy, 0.0)
        self.terrain = (xs, ys)
        self.physics.reset(xs, ys, state)
        self._begin()
        if self._renderer is not None:
            self._renderer.clear()
        if self.render_mode == "human":
            self.render()
        return np.array(self.physics.state), {"legs": (False, False), "outcome": None,
                                              "engine": (0.0, 0.0)}

    @staticmethod
    def _check_clear_of_ground(state, xs, ys):
        """Refuse a start with the hull below the terrain line or a leg wholly under it."""
        hull, *legs = outline(*state[:3])
        depth = -clearance([hull], xs, ys)
        where = f"options['state'][1] (y) == {state[1]}, x = {state[0]:.4g}"
        if depth > 0.0:
            raise ArgumentError(f"{where}: the hull would start {depth:.3g} m below the ground "
                                "(this episode's terrain line); it must lie above it")
        for k, leg in enumerate(legs):
            if np.all(leg[:, 1] < np.interp(leg[:, 0], xs, ys)):
                raise ArgumentError(f"{where}: leg {k} would start buried in the ground "
                                    "(this episode's terrain line); it must reach above it")

    @staticmethod
    def _start_state(options):
        """The start state in ``options`` (ndarray (6,)), or None; checked, see :meth:`reset`."""
        if options is None:
            return None
        if not isinstance(options, dict):
            raise ArgumentError(f"options must be a dict or None, got {type(options).__name__}")
        unknown = set(options) - {"state"}
        if unknown:
            raise ArgumentError(f"options may hold 'state' only, got {sorted(map(str, unknown))}")
        if options.get("state") is None:
            return None
        state = as_array(options["state"], "options['state']", shape=(6,))
        bounds = ((0.0, W, False), (-np.inf, START_Y_MAX, True), (-math.pi, math.pi, True),
                  (-MAX_START_SPEED, MAX_START_SPEED, True),
                  (-MAX_START_SPEED, MAX_START_SPEED, True),
                  (-MAX_START_RATE, MAX_START_RATE, True))
        for i, (value, (lo, hi, closed)) in enumerate(zip(state.tolist(), bounds, strict=True)):
            if not (lo <= value <= hi if closed else lo < value < hi):
                want = (f"<= {hi:.4g}" if lo == -np.inf else
                        f"in [{lo:.4g}, {hi:.4g}]" if closed else f"in ({lo:.4g}, {hi:.4g})")
                raise ArgumentError(
                    f"options['state'][{i}] ({_STATE_NAMES[i]}) == {value}, must be {want}")
        return state

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance one physics step of 0.02 s.

        Parameters
        ----------
        action : array_like, (2,)
            ``[u_main, u_rot]``, clipped to [-1, 1].

        Returns
        -------
        obs : ndarray, (6,)
        reward : float
        terminated, truncated : bool
        info : dict

        Raises
        ------
        DimensionError
            ``action`` is not of shape (2,).
        ArgumentError
            ``action`` holds NaN or inf, or is complex (refused, not cast to its real part).
        EpisodeEnded
            The episode has ended (a :class:`~gymnasium.error.ResetNeeded`); Gymnasium
            leaves a step after the end undefined.
        ResetNeeded
            No episode was started (or the last reset was refused).
        """
        if not self._running:
            self._refuse_step()
        if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind == "f":
            u_main, u_rot = action.tolist()
            if not (math.isfinite(u_main) and math.isfinite(u_rot)):
                as_array(action, "action", shape=(2,))   # raises, naming the bad entry
        else:
            u_main, u_rot = as_array(action, "action", shape=(2,)).tolist()
        main = main_power(u_main)
        side = side_power(u_rot)

        buf = self._dispersion
        if not buf:
            buf.extend(self.np_random.uniform(-1.0, 1.0, _DISPERSION_BLOCK).tolist())
            buf.reverse()                      # pop() then yields the draws in order
        scale = self.dispersion / SCALE
        d0 = buf.pop() * scale
        d1 = buf.pop() * scale

        phys = self.physics
        force = torque = 0.0
        if (self.wind or self.turbulence) and not (phys.leg_contacts[0] or phys.leg_contacts[1]):
            k, j = self._wind_idx, self._torque_idx
            force = self.wind * WIND_POWER * gust(k)
            torque = self.turbulence * TURBULENCE_POWER * gust(j)
            self._wind_idx, self._torque_idx = k + 1, j + 1

        state = phys.step(main, side, d0, d1, force, torque)
        x, y, _, vx, vy, w = state
        self.steps += 1

        legs = (phys.leg_contacts[0] > 0, phys.leg_contacts[1] > 0)
        test = self.success_test
        dist = math.hypot(x - test.goal[0], y - test.goal[1])
        reward = -dist * DT
        outcome = None
        if crashed(phys.hull_contact, legs, self.crash_on):
            outcome, reward = "crash", reward + FAILURE_REWARD
        elif out_of_bounds(x):
            outcome, reward = "out_of_bounds", reward + FAILURE_REWARD
        elif test.holds(dist, vx, vy, w):
            outcome, reward = "success", reward + SUCCESS_REWARD
        terminated, truncated, outcome = self._end(outcome)

        if self.render_mode is not None:
            self._get_renderer().emit(phys.flames, phys.state)
            if self.render_mode == "human":
                self.render()
        return (np.array(state), reward, terminated, truncated,
                {"legs": legs, "outcome": outcome, "engine": (main, side)})

    # -- rendering (the hook, render, close and pickling: scenarios.base.EpisodeEnv) -------
    def _make_renderer(self):
        # (imported here: pygame loads only when a scene is drawn)
        from scenarios.lunar_lander.render import Renderer

        return Renderer(self, self.render_mode, FPS)
