"""A point mass on a line (state [x, v], m and m/s; force in [-1, 1] N on 1 kg, exact
zero-order-hold steps of 0.05 s): come to rest at the goal. A scenario of mpc-koopman that
lives outside it and reaches it only through its public names and an entry point."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from gymnasium import spaces

from mpc_koopman.core.task import Task
from mpc_koopman.core.validation import as_array
from scenarios.base import EpisodeEnv

DT = 0.05
LIMIT = 2.0


def at_goal(x: np.ndarray, goal: float = 1.0) -> bool:
    """Within 5 cm of the goal, slower than 5 cm/s."""
    return bool(abs(x[0] - goal) < 0.05 and abs(x[1]) < 0.05)


class PointMass(EpisodeEnv):
    """The point mass; an episode ends in success, out of bounds (|x| > 2 m) or a timeout."""

    metadata = {"render_modes": [], "render_fps": 20}

    def __init__(self, render_mode: str | None = None, goal: float = 1.0,
                 max_steps: int = 400) -> None:
        self.render_mode = None
        self.goal, self.max_steps = float(goal), int(max_steps)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float64)
        self.state = np.zeros(2)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.state = self.np_random.uniform([-0.5, -0.1], [0.5, 0.1])
        self._begin()
        return self.state.copy(), {"outcome": None}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._running:
            self._refuse_step()
        (u,) = np.clip(as_array(action, "action", shape=(1,)), -1.0, 1.0)
        x, v = self.state
        self.state = np.array([x + DT * v + 0.5 * DT**2 * u, v + DT * u])
        self.steps += 1
        outcome = ("success" if at_goal(self.state, self.goal)
                   else "out_of_bounds" if abs(self.state[0]) > LIMIT else None)
        terminated, truncated, outcome = self._end(outcome)
        return self.state.copy(), -DT * abs(self.state[0] - self.goal), terminated, \
            truncated, {"outcome": outcome}


class PDPilot:
    """A PD law toward the goal, clipped to the input box."""

    def __init__(self, goal: float) -> None:
        self.goal = goal

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return np.clip([2.0 * (self.goal - x[0]) - 2.5 * x[1]], -1.0, 1.0)


def make_task(goal: float = 1.0) -> Task:
    """The point mass's task: come to rest at ``goal`` (m)."""
    return Task(
        name="point_mass_plugin",
        make_env=functools.partial(PointMass, goal=goal),
        x_goal=np.array([goal, 0.0]), Q=np.diag([1.0, 0.1]), R=np.array([[0.1]]),
        u_min=np.array([-1.0]), u_max=np.array([1.0]),
        dead_low=np.array([0.0]), dead_high=np.array([0.0]),
        dt=DT, plane=(0, 1), box=np.array([[-LIMIT, LIMIT], [-1.0, 1.0]]),
        success=functools.partial(at_goal, goal=goal), pilot=PDPilot(goal),
        state_names=("x", "v"), input_names=("force",),
    )
