"""A heuristic PD pilot that flies the lander to a goal and holds it there."""

from __future__ import annotations

import numpy as np

from scenarios.lunar_lander.constants import GOAL, GRAVITY, MAIN_ENGINE_POWER, MAIN_ENGINE_Y

__all__ = ["Pilot", "pilot"]

# Full main thrust on the whole lander (hull 4.817 kg + legs 0.142 kg): 13 * 4/30 N s per step.
_FULL_THRUST = MAIN_ENGINE_POWER * MAIN_ENGINE_Y / 4.9589 * 50.0   # m/s^2, about 17.5


class Pilot:
    """PD pilot: tilt towards the goal with the side engines, hold height with the main one.

    The horizontal error sets a wanted acceleration and hence a tilt (thrust leans the
    lander); the side engines steer the angle to that tilt with a PD law. The vertical error
    sets a wanted vertical acceleration, which the main engine delivers at the power it needs
    (powers under 50 % are rounded to off or 50 %, the engine cannot do less). While far from
    the goal horizontally the pilot keeps extra height, clear of the hills.

    Parameters
    ----------
    goal : tuple of float, (2,)
        Goal position, m.
    kx, kvx : float
        Horizontal position (1/s^2) and velocity (1/s) gains.
    ky, kvy : float
        Vertical gains.
    k_theta, k_omega : float
        Side engine input per rad of angle error and per rad/s of rotation rate.
    max_tilt : float
        Largest tilt asked for, rad.

    Examples
    --------
    >>> u = Pilot()(np.array([10.0, 13.3, 0.0, 0.0, 0.0, 0.0]))   # ndarray, (2,)
    """

    def __init__(self, goal: tuple[float, float] = GOAL, kx: float = 0.6, kvx: float = 1.2,
                 ky: float = 1.5, kvy: float = 2.0, k_theta: float = 8.0, k_omega: float = 3.0,
                 max_tilt: float = 0.3) -> None:
        self.goal = (float(goal[0]), float(goal[1]))
        self.kx, self.kvx, self.ky, self.kvy = kx, kvx, ky, kvy
        self.k_theta, self.k_omega, self.max_tilt = k_theta, k_omega, max_tilt

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Input ``[u_main, u_rot]`` for state ``x``: (2,) for x (6,), or (k, 2) for a batch
        of states (k, 6) (the synthetic participants fly many trials at once)."""
        x = np.asarray(x, dtype=float)
        px, py, th, vx, vy, w = (x[..., i] for i in range(6))
        gx, gy = self.goal
        ax = self.kx * (gx - px) - self.kvx * vx                       # wanted, m/s^2
        tilt = _clip(ax / GRAVITY, -self.max_tilt, self.max_tilt)      # +theta pushes to -x
        u = np.empty(x.shape[:-1] + (2,))
        u[..., 1] = _clip(self.k_theta * (th - tilt) + self.k_omega * w, -1.0, 1.0)

        y_target = gy + 0.5 * np.maximum(np.abs(gx - px) - 1.0, 0.0)
        ay = _clip(self.ky * (y_target - py) - self.kvy * vy, -8.0, 6.0)
        power = (ay - GRAVITY) / (_FULL_THRUST * np.maximum(np.cos(th), 0.5))
        # "on" starts at 0.1 (55 % power), clear of a joystick dead zone that would read a
        # barely positive stick as off
        u[..., 0] = np.where(power < 0.25, -1.0, _clip(2.0 * power - 1.0, 0.1, 1.0))
        return u

    batch = __call__  # the synthetic participants' vectorised entry point


def _clip(a, lo, hi):
    """np.clip without its Python-level overhead (the pilot runs every step)."""
    return np.minimum(np.maximum(a, lo), hi)


pilot = Pilot()
"""The default pilot to the paper's goal (10, 6)."""
