"""The paper's success test: the lander is in the goal circle, slow, and not spinning."""

import math
from dataclasses import dataclass

from scenarios.lunar_lander.constants import (
    GOAL,
    SUCCESS_DIST,
    SUCCESS_OMEGA,
    SUCCESS_VX,
    SUCCESS_VY,
)

__all__ = ["SuccessTest"]


@dataclass(frozen=True)
class SuccessTest:
    """``test(x) -> bool`` for a lander state.

    The authors' test: the hull origin within ``dist`` of the goal, ``|vx| < vx``,
    ``|vy| < vy`` and ``|omega| < omega`` (a later version of theirs relaxed ``vx`` to 1.5).

    Parameters
    ----------
    goal : tuple of float, (2,)
        Goal position, m.
    dist : float
        Largest distance from the goal, m.
    vx, vy : float
        Largest speeds along x and y, m/s.
    omega : float
        Largest rotation rate, rad/s.
    """

    goal: tuple = GOAL
    dist: float = SUCCESS_DIST
    vx: float = SUCCESS_VX
    vy: float = SUCCESS_VY
    omega: float = SUCCESS_OMEGA

    def __call__(self, x):
        """Whether state ``x`` = [x, y, theta, vx, vy, omega] (array_like, (6,)) succeeds."""
        px, py, _, vx, vy, w = (float(v) for v in x)
        return bool(
            math.hypot(px - self.goal[0], py - self.goal[1]) < self.dist
            and abs(vx) < self.vx and abs(vy) < self.vy and abs(w) < self.omega
        )
