"""The lander's rules, in the one place the single environment, the vector environment and
the task read them: the paper's success test (the lander in the goal circle, slow, and not
spinning), the world's side bounds, and which ground contacts are a crash.

Each rule is one function of floats that is the same function of arrays (one entry per
lander): the single environment calls it on a lander's floats, the vector environment on
its landers' arrays, and the comparisons give the same answers to the bit either way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from scenarios.lunar_lander.constants import (
    GOAL,
    SUCCESS_DIST,
    SUCCESS_OMEGA,
    SUCCESS_VX,
    SUCCESS_VY,
    W,
)

__all__ = ["SuccessTest", "crashed", "out_of_bounds"]


def crashed(hull: bool, legs: tuple[bool, bool], crash_on: tuple[str, ...]) -> bool:
    """Whether the ground contacts end the episode as a crash: the hull touches and
    ``"hull"`` is in ``crash_on``, or a leg touches and ``"legs"`` is (``legs``: each leg's
    contact, the original's order)."""
    return bool((hull and "hull" in crash_on) or ((legs[0] or legs[1]) and "legs" in crash_on))


def out_of_bounds(x: Any) -> Any:
    """Whether the hull origin's ``x`` (m; a float or an ndarray (k,)) has left the world,
    ``0 < x < 20``: a bool, or a bool ndarray (k,)."""
    return (x <= 0.0) | (x >= W)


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

    goal: tuple[float, float] = GOAL
    dist: float = SUCCESS_DIST
    vx: float = SUCCESS_VX
    vy: float = SUCCESS_VY
    omega: float = SUCCESS_OMEGA

    def holds(self, dist: Any, vx: Any, vy: Any, omega: Any) -> Any:
        """The rule, on a lander's distance from the goal ``dist`` (m, ``math.hypot`` of the
        hull origin's offset) and its speeds ``vx``, ``vy`` (m/s) and rate ``omega`` (rad/s):
        floats, or ndarrays (k,) alike. Returns a bool, or a bool ndarray (k,)."""
        return ((dist < self.dist) & (abs(vx) < self.vx) & (abs(vy) < self.vy)
                & (abs(omega) < self.omega))

    def __call__(self, x: Any) -> bool:
        """Whether state ``x`` = [x, y, theta, vx, vy, omega] (array_like, (6,)) succeeds."""
        px, py, _, vx, vy, w = (float(v) for v in x)
        return bool(self.holds(math.hypot(px - self.goal[0], py - self.goal[1]), vx, vy, w))
