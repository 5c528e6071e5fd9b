"""What the toolkit needs to know of a scenario, so nothing else in it is scenario-specific.

A scenario package (``scenarios.<name>``) exposes a :class:`Task`: how to make its
environment, the goal, default weights and input limits, the actuators' dead zones, the
success test, the plane box for heat maps and ergodicity, and a heuristic pilot policy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Task"]


@dataclass
class Task:
    """A control task on a scenario.

    Attributes
    ----------
    name : str
        Scenario name (``"lunar_lander"``).
    make_env : callable
        ``make_env(**kwargs) -> gymnasium.Env`` whose observation is the physical state.
    make_vector_env : callable or None
        ``make_vector_env(num_envs, **kwargs) -> gymnasium.vector.VectorEnv`` of
        ``make_env()``'s environments, each flying as it does alone, to the bit; the study
        flies the trials of its larger stages in one (:class:`~mpc_koopman.rollout.Fleet`'s
        ``make_vector``). None: the scenario has none, and each trial steps its own
        environment.
    x_goal : ndarray, (nx,)
        Reference state of the task.
    Q : ndarray, (nx, nx)
        Default state weight.
    R : ndarray, (nu, nu)
        Default input weight.
    u_min, u_max : ndarray, (nu,)
        Input bounds.
    dead_low, dead_high : ndarray, (nu,)
        Per input, the interval [dead_low, dead_high] in which the actuator does nothing
        (``-inf`` for a one-sided zone such as the lander's main engine: u <= 0 is off).
    dt : float
        Seconds per environment step.
    plane : tuple of int
        Indices of the two state components drawn in heat maps (x, y).
    box : ndarray, (2, 2)
        [[x_lo, x_hi], [y_lo, y_hi]] of the plane region for heat maps and ergodicity.
    success : callable
        ``success(x) -> bool`` for a state (nx,).
    pilot : callable
        ``pilot(x) -> u``: a heuristic policy that flies the task (the synthetic participants'
        core).
    state_names, input_names : tuple of str
    safe_set : (H, h) or None
        The safe set ``H x <= h`` (H (m, nx), h (m,)) of the minimal-intervention gates
        (:mod:`~mpc_koopman.shared.safety`); None: the task has none.
    """

    name: str
    make_env: Callable[..., Any]
    x_goal: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    dead_low: np.ndarray
    dead_high: np.ndarray
    dt: float
    plane: tuple[int, int]
    box: np.ndarray
    success: Callable[[np.ndarray], bool]
    pilot: Callable[[np.ndarray], np.ndarray]
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    safe_set: tuple[np.ndarray, np.ndarray] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    make_vector_env: Callable[..., Any] | None = None

    @property
    def nx(self) -> int:
        """The number of states."""
        return len(self.x_goal)

    @property
    def nu(self) -> int:
        """The number of inputs."""
        return len(self.u_min)
