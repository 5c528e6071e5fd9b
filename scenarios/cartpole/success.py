"""The cart-pole's success test: the cart near its goal and slow, the pole up and slow; the
one place the environment and the task read it (:meth:`SuccessTest.holds` is the rule, a
function of floats that is the same function of arrays)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from scenarios.cartpole.constants import TASKS

__all__ = ["SuccessTest", "wrap"]


def wrap(theta: Any) -> Any:
    """An angle (rad; float or ndarray) brought into [-pi, pi): the pole is upright at
    ``wrap(theta) == 0`` however many turns it has made."""
    return (theta + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class SuccessTest:
    """``test(x) -> bool`` for a cart-pole state ``[x, x_dot, theta, theta_dot]``.

    The state passes when ``|x - goal| < x``, ``|x_dot| < x_dot``, ``|wrap(theta)| < theta``
    and ``|theta_dot| < theta_dot`` (the pole upright after any number of turns). An episode
    succeeds when its states pass ``hold_steps`` steps in a row
    (:class:`~scenarios.cartpole.CartPole`); the test itself judges one state.

    Parameters
    ----------
    goal : float
        The cart's goal position, m.
    x, x_dot, theta, theta_dot : float
        Largest distance from the goal (m), speed (m/s), angle from upright (rad) and
        rate (rad/s).
    hold_steps : int
        Steps in a row the test must hold for the episode to succeed.
    """

    goal: float = TASKS["balance"]["goal"]
    x: float = TASKS["balance"]["success"]["x"]
    x_dot: float = TASKS["balance"]["success"]["x_dot"]
    theta: float = TASKS["balance"]["success"]["theta"]
    theta_dot: float = TASKS["balance"]["success"]["theta_dot"]
    hold_steps: int = TASKS["balance"]["hold_steps"]

    @classmethod
    def of(cls, kind: str, goal: float | None = None) -> SuccessTest:
        """The test of task ``kind`` (``"balance"`` or ``"swing-up"``, see
        ``constants.TASKS``), at its goal or at ``goal`` (m)."""
        spec = TASKS[kind]
        return cls(spec["goal"] if goal is None else float(goal), **spec["success"],
                   hold_steps=spec["hold_steps"])

    def holds(self, x: Any, x_dot: Any, theta: Any, theta_dot: Any) -> Any:
        """The rule on the cart's position ``x`` (m) and speed ``x_dot`` (m/s) and the pole's
        angle ``theta`` (rad, any number of turns) and rate ``theta_dot`` (rad/s): floats, or
        ndarrays (k,) alike. Returns a bool, or a bool ndarray (k,)."""
        return ((abs(x - self.goal) < self.x) & (abs(x_dot) < self.x_dot)
                & (abs(wrap(theta)) < self.theta) & (abs(theta_dot) < self.theta_dot))

    def __call__(self, x: Any) -> bool:
        """Whether state ``x`` = [x, x_dot, theta, theta_dot] (array_like, (4,)) passes."""
        px, v, theta, w = (float(e) for e in x)
        return bool(self.holds(px, v, theta, w))
